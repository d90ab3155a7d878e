"""The simulator's mechanisms one by one: the element law's derivative, immersion, the servo, the
compliant fin, the media's switches and calibration."""
import dataclasses

import numpy as np
import pytest
from shapely.geometry import box

import learning.sim.kernel as K
from learning.sim.calibrate import Measurements, calibrate, fin_drag, static_sinkage
from learning.sim.crawler import Crawler, SimConfig
from learning.sim.fin import FinModel, Layer, Mount, bending_stiffness
from learning.sim.media import medium
from learning.sim.morphology import default_morphology
from learning.sim.rft import POPPY_LP, normalised, plate_angles, tilt_terms
from tests.sim_systems import substep_system

M = default_morphology()
T = 20


def gait(phase=np.pi, amp_base=0.5, amp_fin=0.45, fin_offset=0.0):
    t = np.arange(T)
    q = np.zeros((1, T, 4))
    q[0, :, 2] = q[0, :, 3] = amp_base * np.cos(4 * np.pi * t / T)
    q[0, :, 0] = q[0, :, 1] = np.clip(M.neutral_rad[0] + fin_offset + amp_fin * np.sin(4 * np.pi * t / T + phase),
                                      M.limits_rad[0][0], M.limits_rad[0][1])
    return q


# the element law and immersion --------------------------------------------------------------------
def test_the_element_jacobian_is_the_derivative_of_the_element_law():
    coef, _ = normalised(POPPY_LP)
    rng = np.random.default_rng(11)
    f, jac, fp, fm, dummy = np.empty(3), np.empty((3, 3)), np.empty(3), np.empty(3), np.empty((3, 3))
    normals = list(rng.normal(size=(60, 3))) + [np.array([0.0, 0.0, 1.0])] * 10  # tilted, then horizontal
    for n in normals:
        n = n / np.linalg.norm(n)
        e2, c2b, s2b = plate_angles(n)
        a = tilt_terms(coef, c2b, s2b)
        d = rng.normal(size=3) * 0.3
        args = (e2[0], e2[1], *a, coef[5:8].sum(), 0.7, 0.05)
        K.element_force(d[0], d[1], d[2], *args, f, jac, True)
        for j in range(3):
            h = np.zeros(3)
            h[j] = 1e-7
            K.element_force(*(d + h), *args, fp, dummy, False)
            K.element_force(*(d - h), *args, fm, dummy, False)
            assert jac[:, j] == pytest.approx((fp - fm) / 2e-7, rel=1e-3, abs=1e-6)
        K.element_force(0.0, 0.0, 0.0, *args, f, jac, True)  # at rest: the central secant
        assert np.all(f == 0.0) and np.abs(jac).max() > 0.0


def test_compiled_tilt_terms_are_the_fits():
    coef, _ = normalised(POPPY_LP)
    out = np.empty(6)
    for n in np.random.default_rng(2).normal(size=(20, 3)):
        n = n / np.linalg.norm(n)
        e2, c2b, s2b = plate_angles(n)
        got = K.tilt_terms(np.ascontiguousarray(coef), *n, out)
        assert np.allclose(got, e2) and np.allclose(out, tilt_terms(coef, c2b, s2b))


@pytest.mark.parametrize("fn,order", [(K.immersed_depth, 1), (K.immersed_fraction, 0)])
def test_immersion_is_the_mean_over_the_element(fn, order):
    u = (np.arange(400) + 0.5) / 400 * 2 - 1
    for w1, w2 in ((0.3, 0.2), (0.05, 0.4), (0.2, 1e-5)):
        for d in np.linspace(-0.8, 0.8, 33) + 0.013:
            z = d + w1 * u[:, None] + w2 * u[None, :]
            exact = (np.maximum(0.0, z) if order else (z > 0)).mean()
            value, slope = fn(d, w1, w2)
            assert value == pytest.approx(exact, abs=3e-3 if not order else 1e-5)
            h = 1e-6
            assert slope == pytest.approx((fn(d + h, w1, w2)[0] - fn(d - h, w1, w2)[0]) / (2 * h), abs=1e-4)


# one sub-step's balance ---------------------------------------------------------------------------
@pytest.mark.parametrize("servo", [True, False])
def test_the_balance_jacobian_is_its_derivative(servo):
    c = Crawler(M, medium("poppy"), SimConfig(servo=servo))
    rng = np.random.default_rng(1)
    for _ in range(12):
        S = substep_system(c, np.array(M.neutral_rad) + rng.normal(0, 0.3, 4), rng.normal(0, 0.1, 4))
        X, n, _ = S.solve()
        Xp = X + rng.normal(0, 0.05, S.nu) * S.scale
        _, J = S.residual(Xp)
        for j in range(S.nu):
            h = np.zeros(S.nu)
            h[j] = 1e-6 * S.scale[j]
            numeric = (S.residual(Xp + h)[0] - S.residual(Xp - h)[0]) / (2 * h[j])
            assert J[:, j] == pytest.approx(numeric, rel=2e-3, abs=2e-4 * np.abs(numeric).max() + 1e-9)


def test_the_joint_torque_is_the_virtual_work_of_the_element_forces():
    # Q_j = sum_e F_e . dp_e / dq_j, with dp/dq by finite differences of the kinematic chain
    c = Crawler(M, medium("poppy"), SimConfig(servo=False))
    rng = np.random.default_rng(3)
    for _ in range(6):
        qm, dq = np.array(M.neutral_rad) + rng.normal(0, 0.2, 4), rng.normal(0, 0.05, 4)
        S = substep_system(c, qm, dq)
        X, n, _ = S.solve()
        Q = S.generalised_forces(X)
        forces, points = S.element_forces(X)
        for j in range(4):
            h = 1e-7
            dqp, dqm = qm.copy(), qm.copy()
            dqp[j] += h
            dqm[j] -= h
            dp = (S.positions(dqp) - S.positions(dqm)) / (2 * h)
            assert Q[j] == pytest.approx(np.sum(forces * dp[points]), rel=1e-5, abs=1e-9)


# the servo ----------------------------------------------------------------------------------------
XL = M.servo


def _ode(e0, L, h, w0, margin, band, n=200000):
    """Reference: the servo's ODE de/dt = -w0 (u(e) - L) by RK4 on a fine grid."""
    def f(e):
        return -w0 * (np.sign(e) * np.clip((abs(e) - margin) / band, 0, 1) - L)
    e, dt = e0, h / n
    for _ in range(n):
        k1 = f(e)
        k2 = f(e + dt / 2 * k1)
        k3 = f(e + dt / 2 * k2)
        k4 = f(e + dt * k3)
        e += dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return e0 - e


@pytest.mark.parametrize("e0,L,margin", [(0.6, 0.0, 0.0), (0.6, 0.4, 0.0), (-0.3, -0.2, 0.01), (0.05, 0.0, 0.01),
                                         (0.6, 1.3, 0.0), (0.02, 0.5, 0.0)])
def test_the_servo_increment_solves_its_ode_exactly(e0, L, margin):
    w0, band = XL.no_load_speed, XL.band_rad
    assert K.servo_increment(e0, L, 0.05, w0, margin, band) == pytest.approx(
        _ode(e0, L, 0.05, w0, margin, band, n=20000), abs=1e-9)


def test_an_unloaded_joint_reaches_its_target_and_a_load_above_stall_stops_it():
    w0, band = XL.no_load_speed, XL.band_rad
    assert K.servo_increment(0.7, 0.0, 1.0, w0, 0.0, band) == pytest.approx(0.7, abs=1e-12)
    # the joint settles where the drive balances the load: u(e) = L
    d = K.servo_increment(0.7, 0.5, 1.0, w0, 0.0, band)
    assert 0.7 - d == pytest.approx(0.5 * band, abs=1e-9)
    # above stall torque it cannot advance: it is driven back at the speed the surplus load gives
    assert K.servo_increment(0.7, 1.2, 0.01, w0, 0.0, band) == pytest.approx(-0.2 * w0 * 0.01, rel=1e-9)


def test_a_stalled_joint_stops_where_its_torque_balances_the_ground():
    # the fins pushed down into ground far stiffer than the servos: the joints lag their commands
    q = gait(np.pi, fin_offset=-0.3)
    stiff = medium("poppy", zeta_factor=40.0)
    res = Crawler(M, stiff, SimConfig(body="planar")).simulate(q)  # the servos' law, on the cheaper body
    ideal = Crawler(M, stiff, SimConfig(body="planar", servo=False)).simulate(q)
    assert np.abs(res.joints - ideal.joints).max() > 0.1  # the servos could not follow
    assert np.abs(ideal.torque).max() > M.servo.stall_torque  # a kinematic joint would need more than stall
    # where a servo could not follow (its error beyond its band), its torque is on its torque-speed line
    cmd = np.repeat(res.commanded[:, 1:], res.substeps, axis=1)
    err = cmd - res.joints[:, 1:]
    behind = np.abs(err) > M.servo.margin_rad + M.servo.band_rad
    line = M.servo.stall_torque * (np.sign(err) - res.speed / M.servo.no_load_speed)
    assert behind.sum() > 10
    assert np.abs(res.torque[behind] - line[behind]).max() < 0.02 * M.servo.stall_torque


def test_a_higher_supply_voltage_gives_more_torque_and_speed():
    lo, hi = dataclasses.replace(XL, supply_v=6.0), dataclasses.replace(XL, supply_v=8.4)
    assert hi.stall_torque > lo.stall_torque and hi.no_load_speed > lo.no_load_speed
    assert hi.stall_torque / lo.stall_torque == pytest.approx(8.4 / 6.0)
    stiff = medium("poppy", zeta_factor=8.0)
    q = gait(np.pi)
    lag = [np.abs(Crawler(dataclasses.replace(M, servo=s), stiff).simulate(q).joints[:, 1:]
                  - np.repeat(Crawler(M, stiff).commands(q)[:, 1:], 2, axis=1)).mean() for s in (lo, hi)]
    assert lag[1] < lag[0]  # the stronger servo follows its commands more closely


def test_servo_and_layer_data_are_checked():
    with pytest.raises(ValueError, match=r"stall_torque_nm = -0.3 must be a finite number > 0"):
        dataclasses.replace(XL, stall_torque_nm=-0.3)
    with pytest.raises(ValueError, match="modulus_mpa = -5"):
        Layer(1.0, -5.0, 0.3)
    with pytest.raises(ValueError, match="poisson"):
        Layer(1.0, 5000.0, 0.7)


# the compliant fin --------------------------------------------------------------------------------
STACK = tuple(Layer(*l) for l in M.fin_layers)


def test_a_cantilever_strip_under_uniform_load_converges_to_the_beam_solution():
    L, width, q_load = 6.0, 2.0, 0.05  # cm, cm, N/cm
    strip = box(0.0, -width / 2, L, width / 2)
    fin = FinModel.build(strip, 0.0, STACK, 1)
    EI = fin.D * width
    exact = q_load * L**4 / (8 * EI)
    errors = []
    for n in (2, 4, 8, 16, 32):  # the load applied on n stations along the span
        s = (np.arange(n) + 0.5) / n * L
        psi, _ = fin.at(s)
        Q = psi.T @ np.full(n, q_load * L / n)
        a = np.linalg.solve(fin.K, Q)
        errors.append(abs(a @ fin.psi_tip - exact) / exact)
    assert all(b < a for a, b in zip(errors, errors[1:])) and errors[-1] < 1e-3
    # a tip load needs more than the first mode: three modes are exact for it
    fin3 = FinModel.build(strip, 0.0, STACK, 3)
    a = np.linalg.solve(fin3.K, fin3.psi_tip * 0.1)
    assert a @ fin3.psi_tip == pytest.approx(0.1 * L**3 / (3 * EI), rel=1e-9)


def test_a_riveted_mount_plate_adds_its_own_bending_stiffness_over_its_length():
    # a strip clamped at the horn (x = 0) with a plate of the same chord riveted under it up to x = a:
    # the two bend each about its own mid-plane, so over [0, a] the stiffness doubles
    L, width, a = 6.0, 2.0, 2.5  # cm
    strip = box(0.0, -width / 2, L, width / 2)
    bare = FinModel.build(strip, 0.0, STACK, 1)
    mounted = FinModel.build(strip, 4.0, STACK, 1, mount=Mount(box(-1.0, -width / 2, a, width / 2), 0.0, STACK))
    assert mounted.clamp_cm == 0.0 and mounted.length_cm == pytest.approx(L)  # clamped at the horn, not at 4 cm
    # K_11 added by the plate: D c int_0^a psi''^2 ds, psi'' = (12 - 24 x + 12 x^2) / (3 L^2), x = s / L
    x = np.linspace(0.0, a / L, 20001)
    added = bare.D * width * np.trapezoid(((12 - 24 * x + 12 * x**2) / (3 * L**2)) ** 2, x) * L
    assert mounted.K[0, 0] - bare.K[0, 0] == pytest.approx(added, rel=1e-6)
    # and the fin held rigid to its rivets (the old clamp) is stiffer at the tip than the mounted one
    rivets = FinModel.build(strip, a, STACK, 1)
    tip = lambda f: f.psi_tip @ np.linalg.solve(f.K, f.psi_tip)  # noqa: E731 - compliance to a tip load
    assert tip(bare) > tip(mounted) > tip(rivets)


def test_the_design_s_mount_plate_bends_with_its_fin_in_the_rigid_body():
    laminate = Crawler(M, medium("poppy"), SimConfig(body="rigid6"))
    rigid = Crawler(M, medium("poppy"), SimConfig(body="rigid6", mount="rigid"))
    assert laminate.fin.clamp_cm == pytest.approx(M.fin_horn_mm / 10) and rigid.fin.clamp_cm == pytest.approx(M.fin_clamp_mm / 10)
    q = gait(np.pi, fin_offset=-0.2)
    bent, held = laminate.simulate(q), rigid.simulate(q)
    assert np.abs(bent.deflection).max() > 2 * np.abs(held.deflection).max()
    assert Crawler(M, medium("poppy"), SimConfig(body="planar")).fin.clamp_cm == pytest.approx(M.fin_clamp_mm / 10)
    with pytest.raises(ValueError, match=r"mount = 'glued': must be one of laminate, rigid"):
        SimConfig(mount="glued")


def test_bending_stiffness_scales_with_thickness_cubed_and_adds_up_the_stack():
    D = bending_stiffness(STACK)
    for s in (0.5, 2.0):
        assert bending_stiffness(tuple(dataclasses.replace(l, thickness_mm=l.thickness_mm * s) for l in STACK)) == \
            pytest.approx(D * s**3, rel=1e-12)
    one = Layer(2.0, 3000.0, 0.3)
    assert bending_stiffness((one,)) == pytest.approx(3000.0 * 8.0 / 12 / (1 - 0.09))  # E t^3 / 12 (1 - nu^2)
    # an unsymmetric pair bends about its own neutral axis: less than the same plies about the middle
    assert bending_stiffness((Layer(1.0, 3000.0, 0.3), Layer(1.0, 30.0, 0.3))) < bending_stiffness(
        (Layer(1.0, 3000.0, 0.3), Layer(1.0, 3000.0, 0.3))) / 2


def test_an_infinitely_stiff_fin_is_the_rigid_fin_and_a_soft_one_bends():
    planar = SimConfig(body="planar")  # the fin clamped at its rivets
    q = gait(np.pi, fin_offset=-0.2)
    stiff = dataclasses.replace(M, fin_layers=tuple((t, e * 1e6, nu) for t, e, nu in M.fin_layers))
    rigid = Crawler(M, medium("poppy"), SimConfig(body="planar", compliance=False)).simulate(q)
    hard = Crawler(stiff, medium("poppy"), planar).simulate(q)
    assert hard.reward[0] == pytest.approx(rigid.reward[0], rel=1e-6)
    soft = dataclasses.replace(M, fin_layers=tuple((t, e * 1e-3, nu) for t, e, nu in M.fin_layers))
    bent = Crawler(soft, medium("poppy"), planar).simulate(q)
    assert np.abs(bent.deflection).max() > 100 * np.abs(Crawler(M, medium("poppy"), planar).simulate(q).deflection).max()
    assert bent.reward[0] != pytest.approx(rigid.reward[0], rel=1e-2)


def test_a_fin_held_whole_by_its_mount_is_rigid_and_its_loads_finite():
    # a fin that ends inside the mount's clamp: nothing of it is free to bend
    held = dataclasses.replace(M, fin_clamp_mm=float(np.max(np.asarray(M.fin_mm)[:, 0])) + 1.0)
    crawler = Crawler(held, medium("poppy"), SimConfig(body="planar"))  # clamped at its rivets
    assert crawler.fin.modes == 0
    res = crawler.simulate(gait(np.pi, fin_offset=-0.2))
    assert np.isfinite(res.torque).all() and np.isfinite(res.fin_force).all() and res.reward[0] != 0.0


def test_fin_bending_keeps_mirror_symmetry():
    res = Crawler(dataclasses.replace(M, fin_layers=tuple((t, e * 1e-2, nu) for t, e, nu in M.fin_layers)),
                  medium("poppy")).simulate(gait(np.pi))
    assert np.abs(res.deflection[0, :, 0] - res.deflection[0, :, 1]).max() < 1e-12
    assert abs(res.path[0, -1, 1]) < 1e-9


# the media ----------------------------------------------------------------------------------------
def test_cohesion_adds_resistance_at_zero_depth():
    dry, moist = medium("desert", moisture_pct=0.0), medium("desert", moisture_pct=1.59)
    assert dry.cohesion_stress == 0.0 and moist.cohesion_stress > 0.0
    assert medium("desert", moisture_pct=1.59, cohesion=False).cohesion_stress == 0.0
    # wetter (up to 2 %) is stronger, then it levels off (Lanzerstorfer 2019)
    assert medium("desert", moisture_pct=0.87).cohesion_stress < moist.cohesion_stress
    assert medium("desert", moisture_pct=5.0).cohesion_stress == pytest.approx(medium("desert", moisture_pct=2.0).cohesion_stress)
    # a belly resting on moist sand sinks less
    flat = dict(heterogeneity=False)
    assert static_sinkage(M, medium("desert", moisture_pct=1.59, **flat)) < static_sinkage(M, medium("desert", moisture_pct=0.0, **flat))


def test_stirred_ground_resists_less_on_re_entry():
    q = gait(np.pi, amp_base=0.6, fin_offset=-0.2)
    fresh = Crawler(M, medium("poppy", kappa=0.0)).simulate(q)
    stirred = Crawler(M, medium("poppy", kappa=0.3)).simulate(q)
    n = 2 * fresh.substeps  # the first two control steps: no ground has been left and re-entered yet
    assert np.array_equal(fresh.path[:, :n + 1], stirred.path[:, :n + 1])
    # the second gait cycle re-enters the first one's ground (stroke and recovery both: which way the
    # distance goes is the physics' answer, here a little further)
    assert stirred.reward[0] != pytest.approx(fresh.reward[0], rel=1e-6)
    assert Crawler(M, medium("poppy", kappa=0.3, memory=False)).simulate(q).reward[0] == fresh.reward[0]
    # a hand reset leaves the start stirred, the lab's arm smooths it: the first stroke goes less far
    asleft = Crawler(M, medium("poppy", kappa=0.3, reset="as_left")).simulate(q)
    first = T * fresh.substeps // 4
    assert asleft.path[0, first, 0] < stirred.path[0, first, 0]


def test_an_element_re_entering_stirred_ground_feels_it_weakened():
    c = Crawler(M, medium("poppy", kappa=0.3, moisture_pct=2.0, grain_density=2.65, bulk_density=1.5))
    par, flags = c.parameters()
    S0 = substep_system(c, np.array(M.neutral_rad), np.full(4, 0.05))
    elems = [i for i in range(S0.ne) if S0.el[i, K.C_SIDE] >= 0]
    nc = int(flags[K.F_NCELL])
    committed = np.zeros((nc, nc))
    stirred_at = np.full((nc, nc), -10**9, dtype=np.int64)
    target = S0.el[elems[0]]  # stir the first element's cell, deeper than it is, 5 steps ago
    cell = lambda v: int(np.clip(np.floor((v - par[K.P_ORIGIN]) / par[K.P_CELL]), 0, nc - 1))
    ci, cj = cell(target[K.C_PM]), cell(target[K.C_PM + 1])
    committed[ci, cj], stirred_at[ci, cj] = 10.0, 3
    for step, weakened in ((8, True), (4, False)):  # 4: stirred in the step just before: still moving through it
        S = substep_system(c, np.array(M.neutral_rad), np.full(4, 0.05), memory=(committed, stirred_at, step))
        for i in elems:
            same_cell = (cell(S.el[i, K.C_PM]), cell(S.el[i, K.C_PM + 1])) == (ci, cj)
            ratio = S.el[i, K.C_KA] / S0.el[i, K.C_KA]
            assert ratio == pytest.approx(0.7 if (same_cell and weakened) else 1.0)
            if same_cell and weakened:
                assert S.el[i, K.C_KC] == 0.0 and S0.el[i, K.C_KC] > 0.0  # stirred moist ground has lost its cohesion


def test_heterogeneity_switch_and_packing_change_the_ground():
    q = gait(np.pi)
    flat = Crawler(M, medium("desert", heterogeneity=False)).simulate(np.repeat(q, 2, 0), np.random.default_rng(1))
    assert flat.reward[0] == flat.reward[1]
    dense = Crawler(M, medium("poppy", packing=1.0)).simulate(q).reward[0]
    assert dense != pytest.approx(Crawler(M, medium("poppy")).simulate(q).reward[0], rel=1e-3)


def test_non_physical_media_are_refused():
    for kw, text in ((dict(moisture_pct=120), r"moisture_pct = 120: must be in \[0, 100\]"),
                     (dict(grain_mm=-1), r"grain_mm = -1"), (dict(bulk_density=3.0), "bulk_density = 3"),
                     (dict(reset="never"), "reset = 'never'"), (dict(cohesion="yes"), "cohesion = 'yes'")):
        with pytest.raises(ValueError, match=text):
            medium("desert", **kw)
    with pytest.raises(ValueError, match="unknown parameter"):
        medium("poppy", wetness=3)


def test_the_regulariser_is_a_grain_per_control_step():
    assert medium("poppy").eps_cm == pytest.approx(0.1)  # 1 mm poppy seeds
    assert medium("desert").eps_cm == pytest.approx(0.025)


# calibration --------------------------------------------------------------------------------------
def test_calibration_identifies_with_sinkage_and_drag_and_says_when_it_cannot():
    planar = SimConfig(body="planar")  # on the planar body (model 2), whose identifiability this measures
    pol_q = _gaits(6)
    truth = medium("poppy", zeta_factor=1.4, belly_mu=0.42)
    rng = np.random.default_rng(7)
    dist = Crawler(M, truth, planar).simulate(pol_q).reward + rng.normal(0, 2.0, len(pol_q))  # a camera: 2 cm
    gaits_only = calibrate(M, medium("poppy"), Measurements(q=pol_q, distance_cm=tuple(dist)), config=planar)
    full = calibrate(M, medium("poppy"), Measurements(
        sinkage_cm=static_sinkage(M, truth) + rng.normal(0, 0.005), sinkage_sd_cm=0.005,
        drag_depth_cm=(1.0, 2.0), drag_n=tuple(fin_drag(M, truth, d) + rng.normal(0, 0.05) for d in (1.0, 2.0)),
        q=pol_q, distance_cm=tuple(dist)), config=planar)
    for p in ("zeta_factor", "belly_mu"):
        assert abs(full.params[p] - getattr(truth, p)) < 3 * full.sd[p] + 1e-9, p
        assert full.sd[p] < gaits_only.sd[p]
    assert full.sd["zeta_factor"] < 0.05 * 1.4
    assert any("poorly determined" in n or "not separable" in n for n in gaits_only.notes)


def _gaits(n):
    from learning.policy import PeriodicPolicy

    pol = PeriodicPolicy(neutral=M.neutral_rad, limits=M.limits_rad)
    return pol.trajectories(np.random.default_rng(4).standard_normal((n, 4, 10)) * 0.25)
