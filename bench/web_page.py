"""The measurement of bench/web_page.sh: the page opened in headless Chromium; ready times
over fresh loads; then, with the arm moving back and forth through the task API, the state's
latency at the page and the web server process's CPU. Prints a JSON line."""

import argparse
import json
import os
import statistics
import threading
import time
import urllib.request

from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service


def task(url, name, body):
    request = urllib.request.Request(f"{url}api/task/{name}", data=json.dumps({"version": 1, **body}).encode(),
                                     headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=600) as r:
        return json.loads(r.read())


def cpu_s(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def percentile(sorted_values, share):
    if not sorted_values:
        return None
    return round(sorted_values[int(share * (len(sorted_values) - 1))], 2)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--url", required=True)
    p.add_argument("--web-pid", type=int, required=True)
    p.add_argument("--seconds", type=float, default=60)
    args = p.parse_args()
    options = Options()
    for a in ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader",
              "--enable-unsafe-swiftshader", "--window-size=1280,800"]:
        options.add_argument(a)
    options.binary_location = "/usr/bin/chromium"
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
    try:
        ready, steps = [], []
        for _ in range(5):
            # A fresh tab each time: reloading the page over itself would count the old page's
            # teardown (its WebGL context) too.
            driver.get("about:blank")
            driver.get(args.url)
            deadline = time.monotonic() + 30
            value = None
            while value is None and time.monotonic() < deadline:
                time.sleep(0.02)
                value = driver.execute_script("return window.puma && window.puma.readyMs")
            ready.append(value)
            # Where the load's time went: the navigation's own steps and the page's marks.
            steps.append(driver.execute_script(
                "const n = performance.getEntriesByType('navigation')[0];"
                "const m = Object.fromEntries(performance.getEntriesByType('mark')"
                "  .map((e) => [e.name, e.startTime]));"
                "const js = performance.getEntriesByType('resource')"
                "  .filter((r) => r.name.endsWith('.js')).map((r) => r.responseEnd);"
                "return Object.assign({response_end: n.responseEnd,"
                "  scripts_fetched: Math.max(...js),"
                "  dom_content_loaded: n.domContentLoadedEventStart}, m);"))
        assert task(args.url, "calibrate", {})["ok"]
        stop = threading.Event()
        a = [0.0, -0.6, 0.6, 0.0, 0.5, 0.0]
        b = [0.8, -0.3, 0.2, 0.6, -0.5, 0.8]

        def move_back_and_forth():
            goal = a
            while not stop.is_set():
                task(args.url, "move", {"joint_rad": goal, "speed_fraction": 0.5})
                goal = b if goal is a else a

        mover = threading.Thread(target=move_back_and_forth, daemon=True)
        mover.start()
        time.sleep(2)
        driver.execute_script("window.puma.arrivals.length = 0; window.puma.handlerMs.length = 0;"
                              " window.puma.frameMs.length = 0; window.puma.paints.length = 0; window.puma.paintMs.length = 0")
        cpu0, wall0 = cpu_s(args.web_pid), time.monotonic()
        time.sleep(args.seconds)
        cpu1, wall1 = cpu_s(args.web_pid), time.monotonic()
        arrivals = driver.execute_script("return window.puma.arrivals")
        paints = sorted(driver.execute_script("return window.puma.paints"))
        paint_ms = sorted(driver.execute_script("return window.puma.paintMs"))
        handler_ms = sorted(driver.execute_script("return window.puma.handlerMs"))
        frame_ms = sorted(driver.execute_script("return window.puma.frameMs"))
        renderer = driver.execute_script("return window.puma.renderer")
        stop.set()
        latencies = sorted(x[1] for x in arrivals)
        n = len(latencies)
        print(json.dumps({
            "ready_ms": [round(r, 1) for r in ready],
            "ready_median_ms": round(statistics.median(ready), 1),
            # Each step's median time since the navigation began (ms).
            "ready_steps_median_ms": {
                k: round(statistics.median(s[k] for s in steps if k in s), 1)
                for k in steps[0]
            },
            "states": n,
            "states_per_s": round(n / (wall1 - wall0), 1),
            # From the state's publication to its arrival in the page, and to the paint that
            # shows it on screen (the newest state at each animation frame).
            "latency_p50_ms": round(latencies[n // 2], 1),
            "latency_p99_ms": round(latencies[int(0.99 * (n - 1))], 1),
            "latency_max_ms": round(latencies[-1], 1),
            "paints": len(paints),
            "to_screen_p50_ms": percentile(paints, 0.5),
            "to_screen_p99_ms": percentile(paints, 0.99),
            "to_screen_max_ms": percentile(paints, 1.0),
            "paint_p50_ms": percentile(paint_ms, 0.5),
            "paint_p99_ms": percentile(paint_ms, 0.99),
            "web_server_core_fraction": round((cpu1 - cpu0) / (wall1 - wall0), 4),
            # Where the page's time goes: handling one state, drawing one 3D frame.
            "page_handler_p50_ms": percentile(handler_ms, 0.5),
            "page_handler_p99_ms": percentile(handler_ms, 0.99),
            "frames": len(frame_ms),
            "frame_p50_ms": percentile(frame_ms, 0.5),
            "frame_p99_ms": percentile(frame_ms, 0.99),
            "renderer": renderer,
        }))
    finally:
        driver.quit()


if __name__ == "__main__":
    main()
