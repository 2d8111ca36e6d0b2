"""The operator console in a real browser (Debian's Chromium) during a real demo flight.

One flight (a demo costs ~40 s of CPU): the page shows four drones that move, a second tab works
at the same time, Emergency stop does nothing without its guard, Land all lands the simulated
swarm through the runtime's stop path (recorded with origin = console) within 5 s of the click,
and once the run is over the page shows how it ended.
"""

from __future__ import annotations

import time

import numpy as np
from PIL import Image
from selenium.webdriver.common.by import By
from selenium.webdriver.support import expected_conditions
from selenium.webdriver.support.ui import WebDriverWait

from tests.console.console_browser_kit import DemoWithConsole, chromium, drone_marks, wait_for


def _phase(driver) -> str:
    return driver.find_element(By.ID, "phase").get_attribute("data-phase")


def _received(driver) -> int:
    return driver.execute_script("return window.swarmtouchConsole.stats.received")


def test_console_shows_the_flight_and_land_all_lands_it(tmp_path):
    demo = DemoWithConsole(tmp_path / "runs", guidance_s=60.0)
    driver = None
    try:
        assert demo.url.startswith("http://127.0.0.1:")
        driver = chromium(tmp_path / "profile")
        driver.set_page_load_timeout(30)
        driver.get(demo.url)
        wait_for(lambda: _phase(driver) == "guidance", 120, "the guidance phase on the page")
        time.sleep(1.0)
        before = drone_marks(driver)
        assert [d["name"] for d in before] == ["cf1", "cf2", "cf3", "cf4"]
        assert all(d["pos_m"] and d["pos_m"][2] > 0.2 for d in before), before
        moved = [0.0] * 4

        def every_drone_moved() -> bool:
            for k, (a, b) in enumerate(zip(drone_marks(driver), before)):
                moved[k] = max(moved[k], float(np.hypot(a["x"] - b["x"], a["y"] - b["y"])))
            return min(moved) > 5.0

        wait_for(every_drone_moved, 15, "every drone to move on the page (the sweep)")
        shot = tmp_path / "console.png"
        driver.save_screenshot(str(shot))
        image = np.asarray(Image.open(shot).convert("RGB"), float)
        assert image.shape[0] > 500 and image.std() > 20 and len(np.unique(image.reshape(-1, 3), axis=0)) > 50
        assert driver.execute_script("return document.querySelectorAll('#glove .fingertip').length") == 5
        assert int(driver.find_element(By.ID, "chart").get_attribute("data-points")) > 10
        rows = driver.find_elements(By.CSS_SELECTOR, "#drones tbody tr")
        assert len(rows) == 4 and all(" V" in r.text and "up" in r.text for r in rows), [r.text for r in rows]

        # A second tab at the same time: both keep receiving.
        first = driver.current_window_handle
        driver.switch_to.new_window("tab")
        driver.get(demo.url)
        wait_for(lambda: len([d for d in drone_marks(driver) if d["pos_m"]]) == 4, 20, "four drones in tab 2")
        second_count = _received(driver)
        driver.switch_to.window(first)
        first_count = _received(driver)
        time.sleep(1.5)  # ~15 snapshots at 10 Hz: > 5 each, with room for a loaded machine
        assert _received(driver) > first_count + 5
        driver.switch_to.window(driver.window_handles[1])
        assert _received(driver) > second_count + 5
        driver.switch_to.window(first)

        # Emergency stop without its guard: a click asks; cancelling leaves the swarm flying.
        driver.find_element(By.ID, "estop").click()
        alert = WebDriverWait(driver, 5).until(expected_conditions.alert_is_present())
        assert "EMERGENCY STOP" in alert.text
        alert.dismiss()
        # A command without the guard is refused by the server too.
        driver.execute_script("window.swarmtouchConsole.ws.send(JSON.stringify({cmd: 'estop'}))")
        wait_for(lambda: "guard" in driver.find_element(By.ID, "message").text, 5, "the refusal")
        time.sleep(0.5)
        assert _phase(driver) == "guidance"

        clicked_s = time.monotonic()  # CLOCK_MONOTONIC is the machine's: the run and the world stamp it too
        driver.find_element(By.ID, "land").click()
        wait_for(lambda: _phase(driver) in ("landing", "done"), 5, "landing on the page")
        code = demo.wait(60)
        # The run is over and its server gone: the page shows how it ended rather than freezing mid-landing.
        wait_for(lambda: driver.find_element(By.ID, "outcome").is_displayed(), 10, "the run's outcome on the page")
        outcome = driver.find_element(By.ID, "outcome")
        assert outcome.get_attribute("data-ended-by") == "interrupt" and outcome.get_attribute("data-exit-code") == "130"
        assert "every drone landed" in outcome.text, outcome.text
        assert _phase(driver) == "done"
        assert "run over" in driver.find_element(By.ID, "conn").text
    finally:
        if driver is not None:
            driver.quit()
        demo.close()
    output = "".join(demo.lines)
    assert code == 130, output  # INTERRUPTED: stopped on request, every drone landed
    events = demo.events()
    stops = [e for e in events if e["kind"] == "stop_requested"]
    assert stops and stops[0]["origin"] == "console", stops
    assert not [e for e in events if e["kind"] == "fault" and "emergency" in e.get("text", "")]
    truth = np.genfromtxt(demo.run_dir() / "world_truth.csv", delimiter=",", names=True)
    start_s = next(e for e in events if e["kind"] == "start")["monotonic_s"]
    seen_s = start_s + stops[0]["t_s"]  # the loop took the stop and sent the land commands
    z = np.column_stack([truth[f"cf{i}_z_m"] for i in range(1, 5)])
    down = np.flatnonzero((truth["monotonic_s"] > clicked_s) & np.all(z < 0.05, axis=1))
    assert down.size, "the swarm never came below 5 cm"
    landed_s = truth["monotonic_s"][down[0]] - clicked_s
    print(f"Land all: the loop took it {seen_s - clicked_s:.3f} s after the click, every drone below 5 cm "
          f"{landed_s:.2f} s after it")
    # Issue 13: every drone below 5 cm within 5 s of the click (the world's samples on the
    # machine's clock; the simulator's own clock starts before the run's and slips under load,
    # which is how 5.06-6.38 s were once read here). Measured 2.4-2.7 s at load average 5-12,
    # counted from before Selenium's click (its round trip is 0.1-0.3 s of that).
    assert landed_s <= 5.0, (f"landed {landed_s:.2f} s after the click on Land all (the loop took the stop "
                             f"{seen_s - clicked_s:.2f} s after it)")
