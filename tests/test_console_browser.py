"""The operator console in a real browser: Debian's Chromium, headless, driven by Playwright, against a real
console server on a free loopback port. Screenshots go to the test's directory (docs/console.md shows them)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
from conftest import stopped_after_the_test

from bipedbc.data.dataset import validate

BIN = str(Path(sys.executable).parent / "bipedbc")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None and not os.environ.get("BIPEDBC_REQUIRE_BROWSER"):
    pytest.skip("Debian's chromium is not installed (.ci/run installs it)", allow_module_level=True)
playwright = pytest.importorskip("playwright.sync_api")
SHOTS = Path(os.environ.get("BIPEDBC_SCREENSHOTS", "")) if os.environ.get("BIPEDBC_SCREENSHOTS") else None


class Console:
    def __init__(self, *args: str):
        argv = [BIN, "console", "--no-browser", "--port", "0", *args]
        self.proc = stopped_after_the_test(subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                            text=True))
        self.url = self.proc.stdout.readline().strip()
        assert self.url.startswith("http://127.0.0.1:"), self.proc.stderr.read()

    def stop(self) -> subprocess.CompletedProcess:
        self.proc.send_signal(signal.SIGINT)
        out, err = self.proc.communicate(timeout=60)
        return subprocess.CompletedProcess(self.proc.args, self.proc.returncode, out, err)


@pytest.fixture(scope="module")
def browser():
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        yield b
        b.close()


def _shot(page, tmp_path: Path, name: str) -> Path:
    path = tmp_path / f"{name}.png"
    page.screenshot(path=str(path))
    if SHOTS is not None:
        SHOTS.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, SHOTS / path.name)
    return path


def _shown(page, element: str, timeout: float = 15000) -> None:
    page.wait_for_function(f"!document.getElementById('{element}').classList.contains('hidden')", timeout=timeout)


def test_a_person_at_the_keyboard_leans_into_a_push_and_the_episode_is_recorded(browser, tmp_path):
    out = tmp_path / "session"
    console = Console("--out", str(out), "--operator-name", "playwright",
                      "--pushes", "ramp:peak=9,rise=0.6,hold=0.8,start=1.5", "--settle", "0.8")
    try:
        page = browser.new_page(viewport={"width": 1280, "height": 820})
        page.goto(console.url)
        page.wait_for_function("document.getElementById('role').textContent === 'operator'", timeout=15000)
        page.click("#start")
        page.wait_for_function("document.getElementById('countdown').textContent.startsWith('next push')")
        page.keyboard.down("ArrowLeft")  # the push comes from the left: lean against it, onto the left foot
        _shown(page, "push-arrow")
        page.wait_for_timeout(500)
        assert float(page.get_attribute("#push-arrow", "data-force")) > 3.0
        _shown(page, "feedback-arrow")
        assert float(page.get_attribute("#feedback-arrow", "data-force")) > 5.0  # the BFI passes the push on
        assert float(page.get_attribute("#op-com", "cx")) < 0.0  # the operator's body leans left
        _shot(page, tmp_path, "console_push")
        page.keyboard.up("ArrowLeft")
        page.wait_for_selector("#episodes tbody tr", timeout=20000)
        assert page.get_attribute("#episodes tbody tr", "data-outcome") == "survived"
        # a malformed message and a centre of pressure outside the feet: refused, counted, the loop goes on
        page.evaluate("ws.send('{this is not json')")
        page.wait_for_function("document.getElementById('last-refused').textContent.includes('not JSON')")
        page.evaluate("""ws.send(JSON.stringify({type: 'input', cop: 4}))""")
        page.wait_for_function("document.getElementById('last-refused').textContent.includes('outside the feet')")
        page.wait_for_function("Number(document.getElementById('refused').textContent) >= 2")
        _shot(page, tmp_path, "console_recorded")
    finally:
        r = console.stop()
    assert r.returncode == 130
    data = out / "demonstrations.h5"
    assert validate(data) == []
    with h5py.File(data) as f:
        assert list(f["data"]) == ["ep_000000"]
        g = f["data/ep_000000"]
        assert g.attrs["device"] == "keyboard" and g.attrs["operator_name"] == "playwright"
        assert g.attrs["outcome"] == "survived" and g["F_ext"][()].max() == pytest.approx(9.0, abs=0.05)
        assert g["operator_body"][:, 0].min() < -0.02  # the lean the key held, in the record
    assert (tmp_path / "console_push.png").stat().st_size > 10_000


GAMEPAD = """
window.__pad = {axes: [0, 0, 0, 0], buttons: Array.from({length: 17}, () => ({pressed: false, value: 0})),
                rumbles: []};
const pad = {id: 'stub pad', index: 0, connected: true, mapping: 'standard', timestamp: 0,
             get axes() { return window.__pad.axes; }, get buttons() { return window.__pad.buttons; },
             vibrationActuator: {playEffect: (kind, p) => { window.__pad.rumbles.push(p.strongMagnitude);
                                                            return Promise.resolve('complete'); }}};
navigator.getGamepads = () => [pad, null, null, null];
"""


def test_the_gamepad_stick_sets_the_weight_rumble_carries_the_feedback_and_unplugging_aborts(browser, tmp_path):
    out = tmp_path / "pad"
    console = Console("--out", str(out), "--device", "gamepad", "--pushes", "square:amp=10,width=0.3,start=1.2")
    try:
        context = browser.new_context()
        context.add_init_script(GAMEPAD)
        page = context.new_page()
        page.goto(console.url)
        page.wait_for_function("document.getElementById('device').textContent === 'gamepad'", timeout=15000)
        page.click("#start")
        page.evaluate("window.__pad.axes[0] = 0.8")  # the stick: weight onto the right foot
        page.wait_for_function("Number(document.getElementById('op-com').getAttribute('cx')) > 0.01", timeout=15000)
        _shown(page, "push-arrow")
        page.wait_for_function("window.__pad.rumbles.some((m) => m > 0.05)", timeout=10000)
        page.wait_for_function("document.getElementById('countdown').textContent === 'no push left'", timeout=10000)
        page.evaluate("""window.dispatchEvent(Object.assign(new Event('gamepaddisconnected'),
                                                           {gamepad: {index: 0}}))""")
        page.wait_for_selector("#episodes tbody tr[data-outcome='aborted']", timeout=15000)
        _shot(page, tmp_path, "console_gamepad")
    finally:
        console.stop()
    with h5py.File(out / "demonstrations.h5") as f:
        g = f["data/ep_000000"]
        assert g.attrs["device"] == "gamepad" and bool(g.attrs["aborted"])
        assert g["operator_body"][-200:, 3].mean() > 0.02  # the stick's weight shift reached the plate
    assert validate(out / "demonstrations.h5") == []


def test_the_episode_viewer_plays_a_simulate_output_with_a_time_slider(browser, tmp_path):
    sim = tmp_path / "sim"
    r = subprocess.run([BIN, "simulate", "--controller", "frc", "--push", "square:amp=25,width=0.1,start=0.5",
                        "--duration", "1.5", "--no-figure", "--out", str(sim)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    console = Console("--view", str(sim))
    try:
        page = browser.new_page(viewport={"width": 1280, "height": 1100})
        page.goto(console.url)
        _shown(page, "viewer")
        n = int(page.get_attribute("#slider", "max"))
        assert n == pytest.approx(1.5 * 30, abs=2)
        first = page.get_attribute("#robot-trunk", "points")
        page.fill("#slider", str(int(0.55 * 30)))  # during the push
        page.dispatch_event("#slider", "input")
        assert page.inner_text("#viewer-time") == f"{int(0.55 * 30) * 0.0018 * 19:.2f} s"
        assert float(page.get_attribute("#push-arrow", "data-force")) == pytest.approx(25.0)
        assert page.get_attribute("#robot-trunk", "points") != first
        assert page.locator("#plot-push_fx").count() == 1
        _shot(page, tmp_path, "console_viewer")
    finally:
        console.stop()
