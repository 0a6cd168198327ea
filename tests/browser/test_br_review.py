"""In a real browser: after a trial the experimenter opens its review in the console — the scene
shows the trial (the correct trajectory appears), the θ and u_h plots appear, and the time
scrubber moves the robot marker."""

from br_helpers import (
    PATIENCE,
    blue_centroid,
    green_pixels,
    open_page,
    press,
    register,
    run_trial,
    scene_point,
    shot,
    wait_until,
)

WIDER_THAN_THE_PANEL = """() => [...document.querySelectorAll('.mantine-ScrollArea-viewport')]
    .some(v => v.clientWidth > 0 && v.scrollWidth > v.clientWidth + 2)"""


def _plane_shot(page) -> bytes:
    """The FE-RU plane around the neutral posture (not the panel, not the PS gauge)."""
    x, y = scene_point(page, 0.0, 0.0)
    return shot(page, {"x": x - 180, "y": y - 180, "width": 360, "height": 360})


def test_the_review_of_a_recorded_trial_shows_scene_plots_and_scrubs(browser, served):
    console = open_page(browser, served.console)
    code = register(console)
    trial_id = int(run_trial(console, served, "Start familiarisation trial")["trial_id"])
    console.get_by_role("tab", name="Review").click()
    assert green_pixels(_plane_shot(console)) < 30, "the idle live view draws no trajectory"
    # the shared serve holds earlier tests' participants too: pick this test's own
    console.get_by_role("combobox", name="Review participant").click()
    console.get_by_role("option", name=code, exact=True).click()
    trial = console.get_by_role("combobox", name="Stored trial")  # the newest of this participant
    assert wait_until(lambda: trial.input_value().endswith(f"complete (#{trial_id})"), PATIENCE), \
        trial.input_value()
    press(console.get_by_role("button", name="Review this trial"))
    console.get_by_text("Reviewing").first.wait_for()
    # the plots: uPlot's charts, one for θ against θ*, one for u_h
    assert wait_until(lambda: console.locator(".uplot").count() >= 2, PATIENCE), "no plots"
    # the plots fit the panel: its content does not grow wider than its scroll area (they used
    # to widen it by ~50 px a second, for as long as the review was open)
    assert not wait_until(lambda: console.evaluate(WIDER_THAN_THE_PANEL), 5, 0.5), \
        "the review's plots widen the console's panel"
    console.get_by_text("θ(t) against θ*").first.wait_for()
    console.get_by_text("smoothness (SPARC)").first.wait_for()
    # the scene: the trial's correct trajectory is drawn
    assert wait_until(lambda: green_pixels(_plane_shot(console)) > 200, PATIENCE), \
        "the review's scene does not show the trial"
    start = blue_centroid(_plane_shot(console))
    assert start is not None, "no robot marker in the review's scene"
    slider = console.get_by_role("slider")
    slider.first.focus()
    slider.first.press("End")  # scrub to the trial's end

    def moved():
        now = blue_centroid(_plane_shot(console))
        return now is not None and abs(now[0] - start[0]) + abs(now[1] - start[1]) > 10

    assert wait_until(moved, PATIENCE, 0.5), "the scrubber did not move the robot marker"
