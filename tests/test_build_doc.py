"""BUILD.md's laminate sections: the jig steps say which adhesive goes where and warn about the
release pass; a fin-only BUILD.md lists only what must be made."""
from chelonia.design import CrawlerDesign
from chelonia.fabricate.render import render_files


def test_build_sheet_says_which_adhesive_goes_under_which_board_and_warns_about_the_pins(default_files):
    files, _ = default_files
    text = files["BUILD.md"].decode()
    assert "L2 goes on top of L1, L4 goes under L5" in text
    assert "L4 on the empty pins first, backing paper down, then L5 on it" in text
    assert "without turning it over" in text  # the keyed jig takes no flipped pair
    assert "Do not cut the `JIG` circles of this file with the pins in place" in text
    assert "`body/pin-plate.dxf`" in text and "`fins/pin-plate.dxf`" in text
    assert "end flap" in text and "slot" in text  # the arm walls' fold lock


def test_a_fin_only_build_sheet_lists_only_the_fin_sheet():
    files, _ = render_files(CrawlerDesign().with_fin("rectangle"), body_unchanged_from="0123456789ab")
    text = files["BUILD.md"].decode()
    assert "Only the fin sheet needs cutting" in text
    for absent in ("body sheet", "`body/", "IDs 1-4", "printed horns", "cord for the apex", "controller board",
                   "Printed horns", "fold the apex", "servo cases", "fold.png"):
        assert absent not in text, absent
    assert "- fin sheet" in text and "`fins/pin-plate.dxf`" in text and "Unrivet the old fins" in text
    assert "- 4 x OLLO rivet: fins to the fin-mount plates" in text and "buy 5 x OLLO rivet" in text
    assert "## Load check" in text  # a new fin is a new load on the servos and its rivets
    assert "`fins/`:" in text and "`body/`:" not in text  # cut effort of the fin sheet only


def test_stock_sheets_too_small_for_one_sheet_give_several_each_with_its_files():
    d = CrawlerDesign().with_updates({"cut.stock_width_mm": "300", "cut.stock_height_mm": "200"})
    files, summary = render_files(d)
    sheets = sorted({name.split("/")[1] for name in files if name.startswith("body/sheet-")})
    assert sheets == ["sheet-1", "sheet-2"]
    for s in sheets:
        assert {f"body/{s}/pass1-L1-posterboard.dxf", f"body/{s}/pass2-release.dxf", f"body/{s}/pin-plate.dxf"} <= set(files)
        assert summary["sheets"][f"body-{s[-1]}_mm"] == [300.0, 200.0]
    assert summary["sheets"]["fins_mm"] == [300.0, 200.0]
    assert "2 body sheets, 300 x 200 mm" in files["BUILD.md"].decode()


def test_a_pwm_servo_build_sheet_names_channels_not_bus_ids_and_its_horn_fastener():
    from chelonia.fabricate.build_hardware import servo_bom

    sg90 = CrawlerDesign().with_updates({"servo.profile": "sg90", "servo.horn_plate_mm": "4.3"})
    line = servo_bom(sg90)[0]
    assert "on PWM channels 1-4" in line and "IDs" not in line and "servo (PWM) servo" not in line
    assert "IDs 1-4" in servo_bom(CrawlerDesign())[0] and "XL-320 servo" in servo_bom(CrawlerDesign())[0]
