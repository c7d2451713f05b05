"""`puma serve`'s operator page driven in a real browser (Debian's Chromium through Selenium and
chromedriver), the arm watched independently over Zenoh with the observer's credentials:
log in as operator, calibrate, load examples/table2.toml, plan, follow (moving -> holding, the
evaluation shown); press and hold a jog button, release, and the arm holds after the dead-man;
an observer's crafted requests refused by the server; the 3D view's pixels not blank; the page
closed mid-jog stops the arm. Screenshots go to --out. Prints one JSON line of figures."""

import argparse
import http.cookiejar
import json
import os
import sys
import threading
import time
import traceback
import urllib.error
import urllib.request

import websockets.sync.client
import zenoh
from PIL import Image
from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import Select, WebDriverWait


# The browsers this peer started, quit on any exit (a failed check included), so that a held
# jog button never outlives the peer.
DRIVERS = []


def quit_browsers():
    while DRIVERS:
        try:
            DRIVERS.pop().quit()
        except Exception:
            pass


def fail(message):
    quit_browsers()
    print(f"web_peer: {message}", file=sys.stderr, flush=True)
    # Not sys.exit: the Zenoh session's threads would keep the interpreter alive.
    os._exit(1)


def check(condition, message):
    if not condition:
        fail(message)

OPERATOR = ("operator", "sample-operator-password")
OBSERVER = ("observer", "sample-observer-password")


class ArmWatch:
    """The arm's state over Zenoh, as the observer sees it: the newest, and every change of
    the state machine with its wall-clock time."""

    def __init__(self, endpoint, arm="puma560"):
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(OBSERVER[0]))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(OBSERVER[1]))
        self.session = zenoh.open(conf)
        self.lock = threading.Lock()
        self.latest = None
        self.changes = []
        self.sub = self.session.declare_subscriber(f"puma/{arm}/state", self._on_state)

    def _on_state(self, sample):
        s = json.loads(sample.payload.to_string())
        with self.lock:
            if self.latest is None or self.latest["state"] != s["state"]:
                self.changes.append((time.monotonic(), s["state"]))
            self.latest = s

    def state(self):
        with self.lock:
            return self.latest

    def wait(self, what, condition, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            s = self.state()
            if s is not None and condition(s):
                return s, time.monotonic()
            time.sleep(0.005)
        fail(f"timed out after {timeout_s} s waiting for {what}; last state {self.state() and self.state()['state']}")

    def states_since(self, t):
        with self.lock:
            return [name for (when, name) in self.changes if when >= t]


def browser(window="1280,800"):
    options = Options()
    for a in ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
              "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
              f"--window-size={window}"]:
        options.add_argument(a)
    options.binary_location = "/usr/bin/chromium"
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
    DRIVERS.append(driver)
    return driver


def page_value(driver, expression):
    return driver.execute_script(f"return {expression};")


def wait_page(driver, what, expression, timeout_s):
    try:
        WebDriverWait(driver, timeout_s, poll_frequency=0.05).until(lambda d: page_value(d, expression))
    except Exception:
        fail(f"the page: timed out after {timeout_s} s waiting for {what} ({expression}); "
             f"outcome: {driver.find_element(By.ID, 'outcome').text[:400]}")


def log_in(driver, url, user):
    driver.get(url)
    wait_page(driver, "the login dialog", "document.getElementById('login-dialog').open", 30)
    driver.find_element(By.ID, "login-user").send_keys(user[0])
    driver.find_element(By.ID, "login-password").send_keys(user[1])
    driver.find_element(By.ID, "login-submit").click()
    wait_page(driver, "the first states", "window.puma && window.puma.states > 5", 30)


def outcome_of(driver, timeout_s):
    """Waits for the task under way to answer; its reply."""
    wait_page(driver, "the task's outcome", "document.getElementById('outcome').dataset.ok !== 'pending'", timeout_s)
    return page_value(driver, "window.puma.lastOutcome")


def view_pixels(driver, path):
    """The 3D view's share of pixels that are not its background, from a screenshot."""
    driver.find_element(By.CSS_SELECTOR, "#view canvas").screenshot(path)
    image = Image.open(path).convert("RGB")
    background = (0xF7, 0xF7, 0xF5)
    pixels = list(image.get_flattened_data()) if hasattr(image, "get_flattened_data") else list(image.getdata())
    drawn = sum(1 for p in pixels if max(abs(p[i] - background[i]) for i in range(3)) > 8)
    colours = len(set(pixels))
    return drawn / len(pixels), colours


class Http:
    """A cookie-keeping HTTP client of the page's API (what a crafted request would use)."""

    def __init__(self, url):
        self.url = url.rstrip("/")
        self.jar = http.cookiejar.CookieJar()
        self.opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(self.jar))

    def post(self, path, body):
        request = urllib.request.Request(self.url + path, data=json.dumps(body).encode(),
                                         headers={"Content-Type": "application/json"})
        try:
            with self.opener.open(request, timeout=30) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    def get(self, path):
        with self.opener.open(self.url + path, timeout=60) as r:
            return r.status, r.headers.get("Content-Type"), r.read()

    def cookie_header(self):
        return "; ".join(f"{c.name}={c.value}" for c in self.jar)


def hold_jog(driver, button_id):
    driver.find_element(By.CSS_SELECTOR, "nav.tabs button[data-tab='jog']").click()
    button = driver.find_element(By.ID, button_id)
    ActionChains(driver).click_and_hold(button).perform()
    return button


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", required=True)
    parser.add_argument("--endpoint", required=True)
    parser.add_argument("--knots", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--logs", action="store_true", help="the server has a log directory: check the logs panel")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    shot = lambda name: os.path.join(args.out, name)
    figures = {}
    begun = time.monotonic()

    def step(name):
        print(f"web_peer: {time.monotonic() - begun:7.1f} s {name}", file=sys.stderr, flush=True)

    arm = ArmWatch(args.endpoint)
    arm.wait("the arm's first state", lambda s: True, 60)
    wait_for_server(args.url, 60)

    step("log in")
    # Log in as operator; the page is ready with states flowing and the 3D view built.
    driver = browser()
    started = time.monotonic()
    log_in(driver, args.url, OPERATOR)
    wait_page(driver, "the 3D view", "window.puma.viewReady", 30)
    figures["ready_s"] = round(time.monotonic() - started, 3)
    check(page_value(driver, "window.puma.viewError") is None, "the 3D view failed")
    check("operator" in driver.find_element(By.ID, "who").text, "the page does not say who is logged in")

    step("calibrate")
    # Calibrate from the page.
    driver.find_element(By.ID, "calibrate").click()
    o = outcome_of(driver, 240)
    check(o["ok"], f"calibrate: {o}")
    arm.wait("holding after calibration", lambda s: s["state"] == "holding", 30)
    time.sleep(0.5)
    share, colours = view_pixels(driver, shot("view.png"))
    figures["view_drawn_share"] = round(share, 3)
    figures["view_colours"] = colours
    check(share > 0.05 and colours > 50, f"the 3D view looks blank: {share:.3f} drawn, {colours} colours")
    driver.save_screenshot(shot("watch.png"))

    # The controller with gains from the page: computed torque with a1, a2; a gain out of
    # range refused with the field named.
    step("controller")
    Select(driver.find_element(By.ID, "controller-name")).select_by_value("ct")
    driver.find_element(By.ID, "gain-a1_per_s2").send_keys("400")
    driver.find_element(By.ID, "gain-a2_per_s").send_keys("40")
    driver.find_element(By.ID, "controller-switch").click()
    o = outcome_of(driver, 30)
    check(o["ok"], f"controller: {o}")
    arm.wait("the controller ct", lambda s: s["controller"] == "ct", 10)
    a1 = driver.find_element(By.ID, "gain-a1_per_s2")
    a1.clear()
    a1.send_keys("-5")
    driver.find_element(By.ID, "controller-switch").click()
    o = outcome_of(driver, 30)
    check(not o["ok"] and o["error"]["field"] == "a1_per_s2", f"a bad gain: {o}")
    check("a1_per_s2" in driver.find_element(By.ID, "outcome").text, "the bad gain's field is not shown")
    figures["bad_gain"] = o["error"]["message"]

    # Teach: load Table 2, plan, preview, follow.
    step("teach")
    driver.find_element(By.CSS_SELECTOR, "nav.tabs button[data-tab='teach']").click()
    driver.find_element(By.ID, "knots-file").send_keys(os.path.abspath(args.knots))
    wait_page(driver, "the knots loaded", "document.querySelectorAll('#knots tbody tr').length === 4", 30)
    driver.find_element(By.ID, "plan").click()
    o = outcome_of(driver, 60)
    check(o["ok"] and o["plan"]["duration_s"] == 11.0, f"plan: {o}")
    check(len(o["preview"]["t_s"]) > 500, "the plan has no preview")
    check(page_value(driver, "!!document.querySelector('#plot-plan canvas')"), "no preview plot")
    check(page_value(driver, "!document.getElementById('follow').disabled"), "follow is not offered")
    driver.save_screenshot(shot("teach.png"))
    before = time.monotonic()
    driver.find_element(By.ID, "follow").click()
    o = outcome_of(driver, 120)
    check(o["ok"], f"follow: {o}")
    seen = arm.states_since(before)
    check("moving" in seen and seen[-1] == "holding", f"follow: the arm went {seen}")
    text = driver.find_element(By.ID, "outcome").text
    check("evaluation: success" in text, f"the evaluation is not shown: {text[:300]}")
    figures["follow_states"] = seen
    figures["follow_max_error_rad"] = max(o["evaluation"]["max_error_rad"])
    driver.save_screenshot(shot("follow.png"))
    # Knot 2 moved out of reach: the plan is refused and that knot's row highlighted.
    x = driver.find_elements(By.CSS_SELECTOR, "#knots tbody tr")[2].find_elements(By.TAG_NAME, "input")[1]
    x.clear()
    x.send_keys("5")
    driver.find_element(By.ID, "knots-frame").click()
    driver.find_element(By.ID, "plan").click()
    o = outcome_of(driver, 60)
    check(not o["ok"] and "knot 2" in o["error"]["message"], f"the unreachable plan: {o}")
    failing = driver.find_elements(By.CSS_SELECTOR, "#knots tbody tr.failing")
    check(len(failing) == 1 and failing[0].find_element(By.TAG_NAME, "td").text == "2",
          f"the failing knot is not highlighted: {[f.text for f in failing]}")
    check(page_value(driver, "document.getElementById('follow').disabled"), "follow offered for a refused plan")
    figures["refused_plan"] = o["error"]["message"]
    driver.save_screenshot(shot("teach-refused.png"))

    step("jog")
    # Jog: press and hold joint 1 +, release; the dead-man ends the stream.
    q1 = arm.state()["q_rad"][0]
    button = hold_jog(driver, "jog-j1plus")
    arm.wait("streaming", lambda s: s["state"] == "streaming", 20)
    held_from = time.monotonic()
    driver.save_screenshot(shot("jog.png"))
    time.sleep(max(0.0, 1.0 - (time.monotonic() - held_from)))
    # A browser starved of the CPU for over 100 ms (this machine's two cores also run the
    # servo loop and the software renderer) lets the dead-man stop the stream while the
    # button is held, and the next command starts it again: counted, not failed.
    figures["jog_streams_while_held"] = 1 + arm.states_since(held_from).count("streaming")
    streaming_at_release = arm.state()["state"] == "streaming"
    # From the moment the release is asked for (the WebDriver call itself takes a while).
    released = time.monotonic()
    ActionChains(driver).release(button).perform()
    s, held = arm.wait("holding after the release", lambda s: s["state"] == "holding", 20)
    figures["jog_moved_rad"] = round(s["q_rad"][0] - q1, 4)
    figures["release_to_holding_s"] = round(held - released, 3) if streaming_at_release else None
    figures["release_stop_cause"] = s["motion"]["stop_cause"]
    check(s["q_rad"][0] - q1 > 0.02, f"joint 1 moved {s['q_rad'][0] - q1} rad")
    check(s["motion"]["stop_cause"] == "deadman-timeout", f"stop cause {s['motion']['stop_cause']}")

    step("observer")
    # An observer: crafted requests refused by the server itself, the arm unmoved.
    observer = Http(args.url)
    status, body = observer.post("/api/login", {"user": OBSERVER[0], "password": OBSERVER[1]})
    check(status == 200 and body["role"] == "observer", f"observer login: {status} {body}")
    q_before = arm.state()["q_rad"]
    status, body = observer.post("/api/task/home", {"version": 1})
    check(status == 403 and body["error"]["code"] == "forbidden", f"observer's home: {status} {body}")
    status, body = Http(args.url).post("/api/task/home", {"version": 1})
    check(status == 401, f"home without a login: {status} {body}")
    ws_url = args.url.rstrip("/").replace("http://", "ws://") + "/ws"
    with websockets.sync.client.connect(ws_url, additional_headers={"Cookie": observer.cookie_header()}) as ws:
        hello = json.loads(ws.recv(timeout=10))
        check(hello["type"] == "hello" and hello["role"] == "observer", f"observer's hello: {hello}")
        ws.send(json.dumps({"type": "jog", "joint_rad_s": [0.3, 0, 0, 0, 0, 0]}))
        deadline = time.monotonic() + 10
        refused = None
        while refused is None and time.monotonic() < deadline:
            m = json.loads(ws.recv(timeout=10))
            if m["type"] == "refused":
                refused = m["error"]
        check(refused is not None and refused["code"] == "forbidden", f"observer's jog: {refused}")
    time.sleep(0.5)
    s = arm.state()
    moved = max(abs(a - b) for a, b in zip(s["q_rad"], q_before))
    check(s["state"] == "holding" and moved < 1e-3, f"after the observer: {s['state']}, moved {moved}")
    figures["observer_refused"] = True

    if args.logs:
        # The logs panel lists the run being written, with its figures; its ticks download as
        # CSV (an observer may read them).
        step("logs")
        driver.find_element(By.CSS_SELECTOR, "nav.tabs button[data-tab='logs']").click()
        wait_page(driver, "the logs listed", "document.querySelectorAll('#logs tbody tr td a').length > 0", 30)
        status, _, body = observer.get("/api/logs")
        runs = json.loads(body)["runs"]
        mcaps = [r for r in runs if r["file"].endswith(".mcap") and r["info"]]
        check(mcaps, f"no readable MCAP run listed: {runs}")
        check(mcaps[0]["info"]["records"] > 1000 and mcaps[0]["info"]["missing_ticks"] == 0,
              f"the run's figures: {mcaps[0]}")
        status, content_type, body = observer.get(f"/api/logs/{mcaps[0]['file']}?format=csv")
        header = body.split(b"\n", 1)[0].decode()
        check(status == 200 and content_type == "text/csv" and header.startswith("tick,t_s,"),
              f"the CSV download: {status} {content_type} {header[:80]}")
        figures["log_files"] = len(runs)
        figures["log_csv_rows"] = body.count(b"\n") - 1
        driver.save_screenshot(shot("logs.png"))

    step("close mid-jog")
    # The page closed mid-jog: the stream falls silent, the dead-man stops the arm.
    hold_jog(driver, "jog-j1minus")
    arm.wait("streaming again", lambda s: s["state"] == "streaming", 20)
    driver.quit()
    DRIVERS.remove(driver)
    closed = time.monotonic()
    s, held = arm.wait("holding after the page closed", lambda s: s["state"] == "holding", 20)
    figures["close_to_holding_s"] = round(held - closed, 3)
    figures["close_stop_cause"] = s["motion"]["stop_cause"]
    check(s["motion"]["stop_cause"] == "deadman-timeout", f"stop cause after closing {s['motion']['stop_cause']}")

    arm.session.close()
    print(json.dumps(figures))


def wait_for_server(url, timeout_s):
    """Until the web server answers (it may still be joining the network)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with urllib.request.urlopen(url.rstrip("/") + "/api/session", timeout=5):
                return
        except urllib.error.HTTPError:
            return
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            if time.monotonic() > deadline:
                fail(f"the web server at {url} did not answer within {timeout_s} s")
            time.sleep(0.2)


if __name__ == "__main__":
    try:
        main()
    except BaseException:
        # Any error ends the peer at once: the Zenoh session's threads would keep it alive.
        traceback.print_exc()
        quit_browsers()
        sys.stderr.flush()
        os._exit(1)
    quit_browsers()
