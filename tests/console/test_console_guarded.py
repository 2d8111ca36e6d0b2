"""The console off loopback (token) and its Emergency stop held for 1 s, in Chromium during a demo."""

from __future__ import annotations

import time

from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By

from tests.console.console_browser_kit import DemoWithConsole, chromium, drone_marks, wait_for


def test_token_off_loopback_and_emergency_stop_held_for_one_second(tmp_path):
    demo = DemoWithConsole(tmp_path / "runs", "--console-host", "0.0.0.0", guidance_s=60.0)
    driver = None
    try:
        assert "?token=" in demo.url
        url = demo.url.replace("0.0.0.0", "127.0.0.1")
        driver = chromium(tmp_path / "profile")
        driver.set_page_load_timeout(30)
        driver.get(url.split("?")[0])  # without the token: the socket is refused, nothing shows
        time.sleep(3.0)
        assert driver.execute_script("return window.swarmtouchConsole.stats.received") == 0
        assert "not connected" in driver.find_element(By.ID, "conn").text
        assert not [d for d in drone_marks(driver) if d["pos_m"]]

        driver.get(url)
        wait_for(lambda: driver.find_element(By.ID, "phase").get_attribute("data-phase") == "guidance",
                 120, "the guidance phase on the page")
        # A command with a wrong token on a good socket is refused.
        driver.execute_script("window.swarmtouchConsole.ws.send(JSON.stringify({cmd: 'land', token: 'x'}))")
        wait_for(lambda: "token" in driver.find_element(By.ID, "message").text, 5, "the token refusal")
        # A short press is not a hold: it asks, and cancelling keeps the swarm flying.
        button = driver.find_element(By.ID, "estop")
        ActionChains(driver).click_and_hold(button).pause(0.3).release().perform()
        driver.switch_to.alert.dismiss()
        time.sleep(0.5)
        assert driver.find_element(By.ID, "phase").get_attribute("data-phase") == "guidance"
        ActionChains(driver).click_and_hold(button).pause(1.6).release().perform()
        code = demo.wait(60)
        wait_for(lambda: driver.find_element(By.ID, "outcome").is_displayed(), 10, "the run's outcome on the page")
        outcome = driver.find_element(By.ID, "outcome")
        assert outcome.get_attribute("data-ended-by") == "emergency_stop" and "motors cut" in outcome.text
    finally:
        if driver is not None:
            driver.quit()
        demo.close()
    assert code == 4, "".join(demo.lines)  # EMERGENCY_STOP
    faults = [e for e in demo.events() if e["kind"] == "fault" and "emergency stop" in e["text"]]
    assert faults and faults[0]["origin"] == "console", faults
    assert "motors cut by the console" in faults[0]["text"]
