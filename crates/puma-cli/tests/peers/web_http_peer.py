"""`puma serve`'s own web page (no access control) as a plain HTTP and WebSocket client sees it:
the page and its files served, an open session, the URDF the same as `puma export urdf`'s, a
task through the API and the state on the socket; then, the arm faulted by an injected
amplifier fault, the page in Chromium shows the fault in words and the reset's refusal.
Prints one JSON line."""

import argparse
import json
import time
import urllib.error
import urllib.request

from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

import websockets.sync.client


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--url", required=True)
    p.add_argument("--urdf", required=True)
    args = p.parse_args()
    url = args.url.rstrip("/")
    figures = {}
    # The server may still be starting: its page answers within a minute.
    deadline = time.monotonic() + 60
    while True:
        try:
            with urllib.request.urlopen(url + "/", timeout=30) as r:
                page = r.read().decode()
                break
        except urllib.error.URLError:
            assert time.monotonic() < deadline, f"{url} did not answer within 60 s"
            time.sleep(0.1)
    assert r.status == 200 and "<title>openpuma</title>" in page, page[:200]
    with urllib.request.urlopen(url + "/assets/vendor/view3d-libs.min.js", timeout=30) as r:
        assert r.headers.get("Content-Type").startswith("text/javascript")
        figures["view3d_libs_bytes"] = len(r.read())
    with urllib.request.urlopen(url + "/api/session", timeout=30) as r:
        session = json.loads(r.read())
    assert session["access_control"] is False and session["role"] == "operator", session
    with urllib.request.urlopen(url + "/api/robot.urdf", timeout=30) as r:
        served = r.read().decode()
    with open(args.urdf) as f:
        assert served == f.read(), "the served URDF differs from puma export urdf's"
    request = urllib.request.Request(url + "/api/task/calibrate", data=b'{"version": 1}',
                                     headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=300) as r:
        outcome = json.loads(r.read())
    assert outcome["ok"] and outcome["task"] == "calibrate", outcome
    with websockets.sync.client.connect(url.replace("http://", "ws://") + "/ws") as ws:
        hello = json.loads(ws.recv(timeout=10))
        assert hello["type"] == "hello" and hello["client_id"].startswith("web-"), hello
        # Holding after the calibration: the socket's first state may be one published before
        # the reply (the state goes out at 100 Hz, the reply by another path).
        deadline = time.monotonic() + 5
        while True:
            m = json.loads(ws.recv(timeout=10))
            if m["type"] == "state" and m["state"]["state"] == "holding":
                break
            assert m["type"] != "state" or m["state"]["state"] == "calibrating", m["state"]["state"]
            assert time.monotonic() < deadline, "not holding 5 s after the calibration's reply"

        # The injected amplifier fault (joint 2).
        deadline = time.monotonic() + 120
        while m["type"] != "state" or m["state"]["state"] != "fault":
            assert time.monotonic() < deadline, "no fault within 120 s"
            m = json.loads(ws.recv(timeout=10))
        figures["fault_detail"] = m["state"]["fault_detail"]
    options = Options()
    for a in ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader",
              "--enable-unsafe-swiftshader", "--window-size=1280,800"]:
        options.add_argument(a)
    options.binary_location = "/usr/bin/chromium"
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
    try:
        driver.get(url + "/")
        banner = driver.find_element(By.ID, "fault-banner")
        WebDriverWait(driver, 30).until(lambda d: banner.is_displayed())
        text = banner.text
        assert "FAULT amplifier-fault" in text and "joint 2" in text, text
        figures["banner"] = text
        driver.find_element(By.ID, "reset").click()
        outcome = driver.find_element(By.ID, "outcome")
        WebDriverWait(driver, 30).until(lambda d: outcome.get_attribute("data-ok") == "false")
        assert "faulted again" in outcome.text, outcome.text
        figures["reset"] = outcome.text.splitlines()[1]
        driver.save_screenshot("out/web/fault.png")
    finally:
        driver.quit()
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
