"""What the console page costs the browser, in real Chromium against a real server, without a flight:
it draws once per snapshot and nothing between them (no free-running animation frame, no style or
layout pass), draws nothing in a hidden tab and the newest snapshot once the tab is shown again,
and gets the run's layout once per connection instead of in every snapshot."""

from __future__ import annotations

import time

import pytest

from swarmtouch.console.server import ConsoleServer
from tests.console.console_browser_kit import chromium, drone_marks, moving_snapshot, wait_for

#: Counts the page's requestAnimationFrame calls (installed before the page's own script runs).
COUNT_FRAMES = """
window.__framesAsked = 0;
const ask = window.requestAnimationFrame.bind(window);
window.requestAnimationFrame = (f) => { window.__framesAsked += 1; return ask(f); };
"""


def _stats(driver) -> dict:
    return driver.execute_script(
        "const s = window.swarmtouchConsole.stats;"
        "return {received: s.received, draws: s.draws, frames: window.__framesAsked};")


def _passes(driver) -> dict:
    """The renderer's style and layout passes so far (DevTools Performance metrics)."""
    metrics = driver.execute_cdp_cmd("Performance.getMetrics", {})["metrics"]
    return {m["name"]: m["value"] for m in metrics if m["name"] in ("RecalcStyleCount", "LayoutCount")}


@pytest.fixture
def page(tmp_path):
    server = ConsoleServer("127.0.0.1", 0).start()
    driver = None
    try:
        driver = chromium(tmp_path / "profile")
        driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": COUNT_FRAMES})
        driver.execute_cdp_cmd("Performance.enable", {})
        driver.get(server.url)
        wait_for(lambda: "live" in driver.find_element("id", "conn").text, 30, "the page's WebSocket")
        yield server, driver
    finally:
        if driver is not None:
            driver.quit()
        server.stop()


def _feed(server, t_s: float, n: int, gap_s: float = 0.15) -> float:
    for _ in range(n):
        server.slot.put(moving_snapshot(t_s))
        t_s += gap_s
        time.sleep(gap_s)
    return t_s


def test_the_page_draws_once_per_snapshot_and_nothing_between(page):
    server, driver = page
    t_s = _feed(server, 1.0, 10)
    wait_for(lambda: _stats(driver)["draws"] >= 8, 20, "the snapshots drawn")
    time.sleep(0.5)
    drawn = _stats(driver)
    assert drawn["received"] >= 8 and drawn["draws"] <= drawn["received"], drawn
    assert drawn["frames"] <= drawn["received"], drawn  # at most one frame asked per snapshot
    passes = _passes(driver)
    time.sleep(1.5)  # no snapshot: nothing to draw, no frame asked, no style or layout pass
    assert _stats(driver) == drawn
    assert _passes(driver) == passes
    _feed(server, t_s, 1)
    wait_for(lambda: _stats(driver)["draws"] == drawn["draws"] + 1, 10, "the next snapshot drawn")
    marks = drone_marks(driver)
    assert [m["name"] for m in marks] == ["cf1", "cf2", "cf3", "cf4"] and all(m["pos_m"] for m in marks)
    assert driver.execute_script("return document.querySelectorAll('#glove .fingertip').length") == 5


def test_a_hidden_tab_draws_nothing_and_the_newest_once_shown(page):
    server, driver = page
    t_s = _feed(server, 1.0, 3)
    wait_for(lambda: _stats(driver)["draws"] >= 2, 20, "the first snapshots drawn")
    first = driver.current_window_handle
    before = _stats(driver)
    driver.switch_to.new_window("tab")  # the console's tab is now in the background
    assert driver.execute_script("return document.hidden") is False
    t_s = _feed(server, t_s, 10)
    newest = moving_snapshot(t_s)
    server.slot.put(newest)
    time.sleep(0.5)
    driver.close()
    driver.switch_to.window(first)
    wait_for(lambda: _stats(driver)["draws"] > before["draws"], 10, "the shown tab drawing")
    time.sleep(0.5)
    after = _stats(driver)
    assert after["received"] >= before["received"] + 10, (before, after)  # it kept receiving ...
    assert after["draws"] - before["draws"] <= 2, (before, after)  # ... but drew only once shown
    marks = drone_marks(driver)
    assert [m["pos_m"] for m in marks] == [d["pos_m"] for d in newest["drones"]]


def test_the_layout_comes_once_per_connection_and_every_browser_gets_the_same_text():
    import asyncio
    import json

    import aiohttp

    from swarmtouch.console.publisher import Outgoing

    class Tick:  # a captured tick, formatted by the server
        def __init__(self, t_s):
            self.t_s = t_s

        def render(self):
            return {"type": "snapshot", "t_s": self.t_s}

    layout = {"name": "x", "drones": ["cf1"]}
    with ConsoleServer("127.0.0.1", 0) as server:
        async def go(session, url):
            async with session.ws_connect(url, compress=15) as a, session.ws_connect(url) as b:  # a offers deflate
                got = {"a": [], "b": []}
                for k in range(3):
                    server.slot.put(Outgoing(Tick(k), layout, 0.0))
                    for name, ws in (("a", a), ("b", b)):
                        while len([m for m in got[name] if m["type"] == "snapshot"]) <= k:
                            got[name].append(json.loads((await ws.receive(timeout=5)).data))
                extensions = a._response.headers.get("Sec-WebSocket-Extensions")
            async with session.ws_connect(url) as late:
                late_got = [json.loads((await late.receive(timeout=5)).data) for _ in range(2)]
            return got, late_got, extensions

        async def main():
            async with aiohttp.ClientSession() as session:
                return await go(session, f"http://127.0.0.1:{server.port}/ws")

        got, late, extensions = asyncio.run(main())
    assert got["a"] == got["b"]
    for messages in got.values():
        assert messages[0] == {"type": "layout", "layout": layout}
        assert [m["t_s"] for m in messages[1:]] == [0, 1, 2] and all("layout" not in m for m in messages[1:])
    assert late == [{"type": "layout", "layout": layout}, {"type": "snapshot", "t_s": 2, "sent_unix_s": 0.0}]
    assert extensions is None  # no permessage-deflate: not worth the CPU on loopback or a room's network
