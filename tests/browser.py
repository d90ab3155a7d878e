"""Load a page in real headless Chromium over the DevTools protocol: console errors, uncaught exceptions,
failed loads, and whether every image decodes. Used by the report tests; `python -m tests.browser PAGE
[SHOT.png]` prints the same and saves a full-page screenshot."""
from __future__ import annotations

import base64
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import websocket

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-breakpad", "--disable-crash-reporter", "--remote-debugging-port=0", "--remote-debugging-address=127.0.0.1")

# every <img> decoded (or why not), with its natural size
IMAGES_JS = """Promise.all([...document.images].map(img => img.decode().then(
    () => ({alt: img.alt, ok: img.naturalWidth > 0, width: img.naturalWidth, height: img.naturalHeight}),
    e => ({alt: img.alt, ok: false, error: String(e)}))))"""


@dataclass
class PageCheck:
    errors: list[str] = field(default_factory=list)  # console errors, exceptions, failed loads
    images: list[dict] = field(default_factory=list)
    screenshot: bytes | None = None


class _Session:
    def __init__(self, ws: websocket.WebSocket):
        self.ws = ws
        self.next_id = 0
        self.events: list[dict] = []

    def call(self, method: str, timeout: float = 60, **params) -> dict:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)
        raise TimeoutError(method)

    def wait_for(self, event: str, timeout: float = 60) -> None:
        deadline = time.monotonic() + timeout
        while not any(e.get("method") == event for e in self.events):
            if time.monotonic() > deadline:
                raise TimeoutError(event)
            self.events.append(json.loads(self.ws.recv()))


def _errors(events: list[dict]) -> list[str]:
    out = []
    for e in events:
        p = e.get("params", {})
        if e.get("method") == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            out.append("console: " + " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", [])))
        elif e.get("method") == "Runtime.exceptionThrown":
            out.append("exception: " + p.get("exceptionDetails", {}).get("text", ""))
        elif e.get("method") == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            out.append(f"log: {p['entry'].get('text', '')} {p['entry'].get('url', '')}")
        elif e.get("method") == "Network.loadingFailed":
            out.append(f"load failed: {p.get('errorText', '')}")
    return out


def _devtools_port(profile: Path, proc: subprocess.Popen, timeout: float = 60) -> int:
    marker = profile / "DevToolsActivePort"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if marker.exists() and marker.read_text().strip():
            return int(marker.read_text().split()[0])
        if proc.poll() is not None:
            raise RuntimeError(f"chromium exited with {proc.returncode}: {proc.stderr.read()[-2000:]}")
        time.sleep(0.1)
    raise TimeoutError("chromium did not open its DevTools port")


def check_page(chromium: str, page: Path, screenshot: bool = False, width: int = 1280) -> PageCheck:
    """Open `page` in a fresh headless Chromium (its own profile folder) and report what went wrong."""
    # Chromium's helper processes (renderer, utility) may still write into the profile as the browser exits:
    # the whole process group is stopped and waited for before the folder goes
    with tempfile.TemporaryDirectory(prefix="chelonia-chromium-", ignore_cleanup_errors=True) as profile:
        proc = subprocess.Popen([chromium, *FLAGS, f"--user-data-dir={profile}", f"--window-size={width},900",
                                 "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
        try:
            port = _devtools_port(Path(profile), proc)
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30) as r:
                target = next(t for t in json.load(r) if t["type"] == "page")
            ws = websocket.create_connection(target["webSocketDebuggerUrl"], timeout=120, suppress_origin=True)
            s = _Session(ws)
            for domain in ("Page", "Runtime", "Log", "Network"):
                s.call(f"{domain}.enable")
            s.call("Page.navigate", url=page.resolve().as_uri())
            s.wait_for("Page.loadEventFired", timeout=120)
            result = s.call("Runtime.evaluate", expression=IMAGES_JS, awaitPromise=True, returnByValue=True)
            out = PageCheck(images=result["result"].get("value", []))
            if screenshot:
                shot = s.call("Page.captureScreenshot", format="png", captureBeyondViewport=True)
                out.screenshot = base64.b64decode(shot["data"])
            time.sleep(0.2)  # late console messages
            s.ws.settimeout(0.5)
            try:
                while True:
                    s.events.append(json.loads(s.ws.recv()))
            except websocket.WebSocketTimeoutException:
                pass
            out.errors = _errors(s.events)
            ws.close()
            return out
        finally:
            _stop_group(proc)


def _stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM to Chromium's process group, SIGKILL to what is left after a grace, until no member answers."""
    for sig, grace in ((signal.SIGTERM, 20.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            continue
        deadline = time.monotonic() + 5.0  # helpers outlive the browser briefly
        while time.monotonic() < deadline:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.05)


if __name__ == "__main__":
    import shutil

    res = check_page(shutil.which("chromium") or "chromium", Path(sys.argv[1]), screenshot=len(sys.argv) > 2)
    print(json.dumps({"errors": res.errors, "images": res.images}, indent=1))
    if res.screenshot:
        Path(sys.argv[2]).write_bytes(res.screenshot)
