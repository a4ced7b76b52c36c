import re

from replay.reports.html import Page


def test_every_heading_has_its_own_anchor_and_the_navigation_points_at_level_two(tmp_path):
    page = Page("t", tmp_path)
    page.heading("Table I").heading("Per data set").heading("day1_a", level=3).heading("Supervisor threshold sweep")
    text = page.render()
    ids = re.findall(r"id='([^']+)'", text)
    assert len(ids) == 4 and len(set(ids)) == 4
    nav = dict((t, a) for a, t in re.findall(r"<a href='#([^']+)'>([^<]+)</a>", text))
    assert list(nav) == ["Table I", "Per data set", "Supervisor threshold sweep"]
    assert re.search(rf"<h2 id='{nav['Supervisor threshold sweep']}'>Supervisor threshold sweep</h2>", text)
