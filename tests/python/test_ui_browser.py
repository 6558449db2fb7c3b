"""The viewer in a real headless Chromium (Debian's chromium and chromium-driver, installed by make setup):
open the page, run, step to a frame, drag a joint, Apply, and check the graph file, what was recomputed, and
that the new frame is what a cold run of the corrected graph gives. SWGRAPH_SCREENSHOT=FILE keeps the page's
screenshot (the README's: docs/ui.png)."""
import os
import shutil
import time

import numpy as np
import pytest

import swgraph
from conftest import run_cli
from swgraph import srgb
from swgraph.corrections import pose_keys
from swgraph.skeleton import Skeleton
from ui_graph import ui_graph

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(not (CHROMIUM and DRIVER),
                                reason="needs Debian's chromium and chromium-driver (make setup installs them)")
webdriver = pytest.importorskip("selenium.webdriver", reason="needs selenium (make setup installs it)")
pytest.importorskip("aiohttp", reason="swgraph ui needs aiohttp (make setup installs it)")
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402

from swgraph.ui.server import Server  # noqa: E402


def wait(driver, script, timeout=240):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if driver.execute_script(script):
            return
        time.sleep(0.05)
    raise AssertionError(f"the page never made `{script}` true; status: "
                         f"{driver.find_element(By.ID, 'status').text}")


@pytest.fixture
def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1300,900"):
        options.add_argument(a)
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    yield driver
    driver.quit()


def test_drag_a_joint_apply_and_the_rerun_is_a_cold_run_of_the_corrected_graph(tmp_path, browser):
    path = ui_graph(tmp_path / "shot")
    original = path.read_bytes()
    server = Server(str(path), port=0)
    server.start()
    try:
        browser.get(server.url)
        wait(browser, "return document.body.dataset.loaded === '0'")  # frame 0 on screen (computed for it)
        browser.find_element(By.ID, "run").click()
        wait(browser, "return document.body.dataset.lastRun === '1'")

        # Step to frame 4 as in every viewer, and back and forth.
        page = browser.find_element(By.TAG_NAME, "body")
        for key in (Keys.END, Keys.HOME) + (Keys.ARROW_RIGHT,) * 5 + (Keys.ARROW_LEFT,):
            page.send_keys(key)
        wait(browser, "return document.body.dataset.loaded === '4'")
        assert browser.find_element(By.ID, "frame").text == "4"

        # Drag the left hand (the left forearm's end) 24 px right and 16 px up, on screen.
        tracked = browser.execute_script("return swgraphUI.pose.links")
        joint = browser.execute_script(
            "return swgraphUI.joints.findIndex(j => j.members.length === 1 && j.members[0][0] === 'l_forearm'"
            " && j.members[0][1] === 1)")
        assert joint >= 0
        at = browser.execute_script(f"return swgraphUI.jointScreenPosition({joint})")
        canvas = browser.find_element(By.ID, "view")
        r = canvas.rect
        scale = browser.execute_script("return document.getElementById('view').width") / r["width"]
        (ActionChains(browser)
         .move_to_element_with_offset(canvas, int(at["x"] - r["x"] - r["width"] / 2),
                                      int(at["y"] - r["y"] - r["height"] / 2))
         .click_and_hold().move_by_offset(12, -8).move_by_offset(12, -8).release().perform())
        dragged = browser.execute_script("return swgraphUI.pose.links")
        moved = np.subtract(dragged["l_forearm"][1], tracked["l_forearm"][1])
        np.testing.assert_allclose(moved, [24 * scale, -16 * scale], atol=2 * scale)
        assert dragged["l_upper_arm"] == tracked["l_upper_arm"]
        browser.find_element(By.ID, "apply").click()
        wait(browser, "return document.body.dataset.lastRun === '2'")
        assert browser.execute_script("return document.body.dataset.loaded") == "4"
        if os.environ.get("SWGRAPH_SCREENSHOT"):
            browser.save_screenshot(os.environ["SWGRAPH_SCREENSHOT"])

        # The key is in the graph file: the pose as dragged, every other line as it was.
        g = swgraph.load(str(path))
        assert pose_keys(g, "track") == [4]
        keyed = np.asarray(g.nodes["track"].params["pose"].keys[4]).reshape(-1, 2, 2)
        names = [l.name for l in Skeleton.load("full19").links]
        np.testing.assert_allclose(keyed[names.index("l_forearm")][1], dragged["l_forearm"][1], atol=1e-3)
        # Only frames 4-7 of the tracker were computed again.
        last = server.session.state()["last"]
        outputs = len(swgraph.node_types()["Track"]["outputs"])
        assert last["ok"] and last["nodes"]["track"]["computed"] == 4 * outputs
        assert last["nodes"]["track"]["cached"] == 4 * outputs
        assert last["nodes"]["write_matte"]["computed"] == 4

        # What the page shows at frame 4 now is what a cold run of the corrected graph gives.
        cold = tmp_path / "cold"
        cold.mkdir()
        (cold / "g.yaml").write_bytes(path.read_bytes())
        assert run_cli("run", cold / "g.yaml", "--quiet").returncode == 0
        for t in range(8):
            name = f"out/matte.{t:04d}.png"
            assert (path.parent / name).read_bytes() == (cold / name).read_bytes()
        shown = browser.execute_script("""
            const c = document.createElement('canvas'); c.width = 854; c.height = 480;
            const g = c.getContext('2d'); g.drawImage(swgraphUI.plate, 0, 0);
            return Array.from(g.getImageData(0, 0, 854, 480).data.filter((v, i) => i % 4 === 0).slice(0, 4000));""")
        plate = swgraph.load(str(cold / "g.yaml")).value("plate.image", 4).full()[..., 0]
        expect = np.clip(srgb.encode(plate.ravel()[:4000]), 0, 1) * 255
        assert np.abs(np.asarray(shown, float) - expect).max() <= 1.5
        pose_now = server.session.graph().value("track.pose", 5, cache=server.session.cache)
        pose_cold = swgraph.load(str(cold / "g.yaml")).value("track.pose", 5)
        assert np.array_equal(pose_now, pose_cold)

        # Undo: the key goes, the file is the user's again, and the run after it finds everything cached.
        browser.find_element(By.ID, "undo").click()
        wait(browser, "return document.body.dataset.lastRun === '3'")
        assert path.read_bytes() == original
        assert server.session.state()["last"]["nodes"]["track"]["computed"] == 0
    finally:
        server.stop()


def test_the_paint_scripts_regions_over_the_still_an_op_edited_and_applied(tmp_path, browser):
    from ui_graph import serving_paint
    with serving_paint(tmp_path / "room") as (server, path, script):
        original = script.read_text()
        browser.get(server.url)
        wait(browser, "return swgraphUI.paint !== null && document.body.dataset.loaded === '0'")
        browser.find_element(By.ID, "paint-still").click()
        wait(browser, "return document.body.dataset.loaded === '0' && swgraphUI.base === 'scene.view'")
        boxes = browser.find_elements(By.CSS_SELECTOR, "#paint-ops textarea")
        assert len(boxes) == 12
        boxes[1].click()  # the floor's plane: its region is filled over the still
        pixel = """const g = document.getElementById('view').getContext('2d');
                   return Array.from(g.getImageData(100, 470, 1, 1).data);"""
        plain = """const c = document.createElement('canvas'); c.width = 854; c.height = 480;
                   const g = c.getContext('2d'); g.drawImage(swgraphUI.plate, 0, 0);
                   return Array.from(g.getImageData(100, 470, 1, 1).data);"""
        shown, still = browser.execute_script(pixel), browser.execute_script(plain)
        expect = [0.75 * v + 0.25 * t for v, t in zip(still[:3], (100, 200, 255))]  # the fill, 25% over it
        assert np.abs(np.subtract(shown[:3], expect)).max() <= 2 and shown[:3] != still[:3]
        # The floor 10% farther, typed into its op, applied: the script's floor line changes and the graph runs.
        op = browser.execute_script("return swgraphUI.paint.ops[1]")
        op["points"] = [[x, y, round(z * 1.1, 4)] for x, y, z in op["points"]]
        boxes[1].clear()
        boxes[1].send_keys(__import__("json").dumps(op))
        browser.find_element(By.ID, "paint-apply").click()
        wait(browser, "return document.body.dataset.lastRun === '1'")
        after = script.read_text().splitlines()
        changed = [i for i, (a, b) in enumerate(zip(original.splitlines(), after)) if a != b]
        assert len(changed) == 1 and "7.9974" not in after[changed[0]] and "8.7971" in after[changed[0]]
        assert server.session.state()["last"]["ok"]
