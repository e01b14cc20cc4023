#!/usr/bin/env python3
"""Loads the web example in headless Chromium with WebGPU and reports its colour-bleeding check.

Serves `web/` on localhost (a secure context, as WebGPU needs), opens `index.html?check` in
Chromium driven over the DevTools protocol on a pipe (standard library only: no WebDriver, no
npm), and waits until the page's title holds the app's `TRACED_GI_CHECK PASS|FAIL ...` line or
the page records a failure below it (device lost, an uncaptured WebGPU error, an exception).
Prints the adapter, the verdict and the browser console's errors; saves a screenshot; exits 0 on
PASS, 1 on FAIL or timeout. `../shared/notes/web.md` has why these flags and this protocol.
"""

import argparse
import base64
import functools
import http.server
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time

WEB = os.path.dirname(os.path.abspath(__file__))

# SwiftShader's Vulkan inside Chromium is the WebGPU adapter on a machine without a GPU; without
# the ANGLE/Vulkan flags the canvas cannot present, and without --enable-unsafe-webgpu Linux gets
# no adapter at all.
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--enable-unsafe-webgpu",
    "--enable-features=Vulkan",
    "--use-angle=swiftshader",
    "--use-vulkan=swiftshader",
    "--remote-debugging-pipe",
    "--no-first-run",
    "--window-size=800,600",
]


class Quiet(http.server.SimpleHTTPRequestHandler):
    extensions_map = {
        **http.server.SimpleHTTPRequestHandler.extensions_map,
        ".wasm": "application/wasm",
        ".js": "text/javascript",
    }

    def log_message(self, *args):
        pass


def serve():
    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(Quiet, directory=WEB)
    )
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


class DevTools:
    """The DevTools protocol over Chromium's pipe: fd 3 in, fd 4 out, NUL-terminated JSON."""

    def __init__(self, browser, profile):
        to_chrome_r, self.to_chrome = os.pipe()
        self.from_chrome, from_chrome_w = os.pipe()
        # Chromium reads commands on fd 3 and writes replies on fd 4.

        def child_fds():
            os.dup2(to_chrome_r, 3)
            os.dup2(from_chrome_w, 4)

        self.process = subprocess.Popen(
            [browser, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=child_fds,
            # Our pipe ends are not inheritable; dup2 made fds 3 and 4 so, and nothing else leaks.
            close_fds=False,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self.next_id = 0
        self.buffer = b""
        self.events = []
        self.replies = {}
        self.lock = threading.Lock()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        while True:
            try:
                chunk = os.read(self.from_chrome, 1 << 16)
            except OSError:
                return
            if not chunk:
                return
            self.buffer += chunk
            while b"\0" in self.buffer:
                message, self.buffer = self.buffer.split(b"\0", 1)
                message = json.loads(message)
                with self.lock:
                    if "id" in message:
                        self.replies[message["id"]] = message
                    else:
                        self.events.append(message)

    def call(self, method, params=None, session=None, timeout=30):
        self.next_id += 1
        message = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self.to_chrome, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                reply = self.replies.pop(self.next_id, None)
            if reply is not None:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            if self.process.poll() is not None:
                raise RuntimeError(f"the browser exited ({self.process.returncode})")
            time.sleep(0.02)
        raise TimeoutError(f"{method}: no reply in {timeout} s")

    def take_events(self):
        with self.lock:
            events, self.events = self.events, []
        return events

    def close(self):
        try:
            self.call("Browser.close", timeout=5)
        except Exception:
            pass
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()


def console_text(event):
    args = event["params"].get("args", [])
    return " ".join(str(a.get("value", a.get("description", ""))) for a in args)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--browser", default=None, help="Chromium binary (default: found on PATH)")
    parser.add_argument("--query", default="check", help="the page's flags (default: check)")
    parser.add_argument("--timeout", type=float, default=300, help="seconds to wait for a verdict")
    parser.add_argument("--screenshot", default=None, help="where to save the page as PNG")
    args = parser.parse_args()

    browser = args.browser or next(
        (b for b in ("chromium-headless-shell", "chromium", "google-chrome") if shutil.which(b)),
        None,
    )
    if browser is None:
        print("TRACED_GI_CHECK FAIL no Chromium found (apt-get install chromium-headless-shell)")
        return 1
    if not os.path.exists(os.path.join(WEB, "pkg", "cornell_box.js")):
        print("TRACED_GI_CHECK FAIL web/pkg is missing: run web/build.sh first")
        return 1

    server = serve()
    url = f"http://127.0.0.1:{server.server_address[1]}/index.html?{args.query}"
    profile = tempfile.mkdtemp(prefix="traced_gi_chromium_")
    devtools = DevTools(browser, profile)
    verdict, state, errors, logs = None, {}, [], []
    start = time.monotonic()
    try:
        target = devtools.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = devtools.call(
            "Target.attachToTarget", {"targetId": target, "flatten": True}
        )["sessionId"]
        devtools.call("Runtime.enable", session=session)
        devtools.call("Page.enable", session=session)
        devtools.call("Page.navigate", {"url": url}, session=session)
        expression = (
            "JSON.stringify({title: document.title,"
            " failure: window.tracedGi && window.tracedGi.failure,"
            " adapter: window.tracedGi && window.tracedGi.adapter})"
        )
        while time.monotonic() - start < args.timeout:
            for event in devtools.take_events():
                method = event.get("method")
                if method == "Runtime.consoleAPICalled":
                    text = console_text(event)
                    logs.append(text)
                    if event["params"].get("type") in ("error", "warning"):
                        errors.append(text)
                elif method == "Runtime.exceptionThrown":
                    details = event["params"]["exceptionDetails"]
                    errors.append(
                        details.get("exception", {}).get("description", details.get("text"))
                    )
                elif method == "Inspector.targetCrashed":
                    verdict = "TRACED_GI_CHECK FAIL the page crashed"
            if verdict:
                break
            result = devtools.call(
                "Runtime.evaluate",
                {"expression": expression, "returnByValue": True},
                session=session,
            )
            state = json.loads(result["result"]["value"])
            if state.get("failure"):
                verdict = state["failure"]
                break
            if state.get("title", "").startswith("TRACED_GI_CHECK"):
                verdict = state["title"]
                break
            time.sleep(0.5)
        if verdict is None:
            verdict = (
                f"TRACED_GI_CHECK FAIL no verdict in {args.timeout:.0f} s "
                f"(title: {state.get('title')!r})"
            )
        if args.screenshot:
            shot = devtools.call("Page.captureScreenshot", {"format": "png"}, session=session)
            with open(args.screenshot, "wb") as f:
                f.write(base64.b64decode(shot["data"]))
    except Exception as e:  # the browser died or the protocol failed: a FAIL, said why
        verdict = f"TRACED_GI_CHECK FAIL {type(e).__name__}: {e}"
    finally:
        devtools.close()
        server.shutdown()
        shutil.rmtree(profile, ignore_errors=True)

    # wgpu reports validation errors and Rust panics through the console too.
    fatal = ("panicked at", "Caught rendering error", "Caught DeviceLost", "Validation Error")
    fatal_lines = [e for e in errors if any(f in e for f in fatal)]
    if fatal_lines and verdict.startswith("TRACED_GI_CHECK PASS"):
        verdict = f"TRACED_GI_CHECK FAIL the console reported: {fatal_lines[0][:300]}"
    seconds = time.monotonic() - start
    print(f"browser: {browser}; WebGPU adapter: {state.get('adapter') or 'none reported'}")
    print(f"web: {verdict}")
    print(f"(page loaded and checked in {seconds:.0f} s)")
    # Errors the page logged (wgpu and Bevy log through the console), a few of the last.
    noise = ("Using exceptions for control flow",)
    shown = [e for e in errors if not any(n in e for n in noise)]
    if shown:
        print(f"console errors and warnings ({len(shown)}), last 10:")
        for line in shown[-10:]:
            print("  " + line[:400])
    if not verdict.startswith("TRACED_GI_CHECK PASS"):
        print("console, last 20 lines:")
        for line in logs[-20:]:
            print("  " + line[:400])
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
