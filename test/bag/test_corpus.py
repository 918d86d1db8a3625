"""Every bag tool on every bag of the corpus (:mod:`corpus`): bags other people's writers make.

No traceback, exit codes as documented (0; 1 for an export that finds fewer messages than the
bag says; 2 for a bag that cannot be read), counts equal to what the mcap library reads, and
inputs unchanged except where reindex says it wrote.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import corpus


@pytest.fixture(scope="module")
def items(tmp_path_factory: pytest.TempPathFactory) -> list[corpus.Item]:
    """The corpus, built once for this module."""
    return corpus.build(tmp_path_factory.mktemp("corpus"))


@pytest.fixture(scope="module")
def digests(items: list[corpus.Item]) -> dict[str, str]:
    """sha256 of every item before any tool ran."""
    return {item.name: corpus.sha256(item.path) for item in items}


def _rows(out: str) -> dict[str, int]:
    """topic -> rows of export's output lines."""
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r"^(\S+): .* \((\d+) rows\)$", out, re.MULTILINE)}


def _one_line_error(outcome: corpus.Outcome, name: str) -> str:
    assert outcome.rc == 2, (name, outcome)
    lines = outcome.err.strip().splitlines()
    assert len(lines) == 1 and "error:" in lines[0], (name, outcome.err)
    return lines[0]


def test_info(items: list[corpus.Item], digests: dict[str, str]) -> None:
    for item in items:
        text = corpus.run_cli(["info", str(item.path)])
        assert not text.traceback, (item.name, text.traceback)
        if not item.readable:
            line = _one_line_error(text, item.name)
            assert ("reindex" in line) == (item.recoverable is not None), line
            continue
        assert text.rc == 0, (item.name, text.err)
        for topic, n in item.counts.items():
            assert re.search(rf"Topic: {re.escape(topic)} \| .* \| Count: {n} \|", text.out), (
                item.name, topic, text.out)
        for topic, n in item.services.items():
            service = topic.removesuffix("/_service_event")
            assert f"Service: {service} | " in text.out and f"Event Count: {n} |" in text.out
            assert f"Topic: {topic} " not in text.out, item.name
        if item.services:
            assert re.search(rf"^Services: +{len(item.services)}$", text.out, re.MULTILINE)
        doc = json.loads(corpus.run_cli(["info", "--json", str(item.path)]).out)
        assert {t["name"]: t["count"] for t in doc["topics"]} == item.counts, item.name
        assert len(doc["services"]) == len(item.services), item.name
        assert corpus.sha256(item.path) == digests[item.name], item.name


def test_export(items: list[corpus.Item], digests: dict[str, str], tmp_path: Path) -> None:
    for item in items:
        every = corpus.run_tool(item, "export", tmp_path)
        one = corpus.run_tool(item, "export-topic", tmp_path)
        assert not every.traceback and not one.traceback, (item.name, every, one)
        if not item.readable:
            _one_line_error(every, item.name)
            _one_line_error(one, item.name)
            assert not (tmp_path / f"{item.name}-all").exists()
            continue
        assert every.rc == (1 if item.claims_more else 0), (item.name, every.err)
        expected = {t: n for t, n in {**item.counts, **item.services}.items()
                    if t not in item.undecodable}
        assert _rows(every.out) == expected, item.name
        for topic in item.undecodable:  # skipped with one line naming it
            assert re.search(rf"note: .*skipped {topic}: ", every.err), every.err
        if item.claims_more:
            assert "fewer messages than the bag says" in every.err
        assert one.rc == 0 and _rows(one.out) == {"/num": item.counts["/num"]}, item.name
        assert corpus.sha256(item.path) == digests[item.name], item.name


def test_metrics(items: list[corpus.Item], digests: dict[str, str], tmp_path: Path) -> None:
    for item in items:
        outcome = corpus.run_tool(item, "metrics", tmp_path)
        assert not outcome.traceback, (item.name, outcome.traceback)
        line = _one_line_error(outcome, item.name)  # none of them has a robot
        if item.readable:
            assert "no robot" in line, line
        else:  # what is wrong, and reindex only where it can help
            assert ("truncated" in line) == ("reindex" in line) == (
                item.recoverable is not None), line
            assert item.recoverable is not None or "profile" in line, line
        assert corpus.sha256(item.path) == digests[item.name], item.name


def test_reindex(items: list[corpus.Item], tmp_path: Path) -> None:
    for item in items:
        outcome = corpus.run_tool(item, "reindex", tmp_path)
        assert not outcome.traceback, (item.name, outcome.traceback)
        if item.path.is_file():
            assert "reindex takes the directory" in _one_line_error(outcome, item.name)
            continue
        assert outcome.rc == 0, (item.name, outcome.err)
        copy = tmp_path / f"reindex-{item.name}" / item.name
        if item.recoverable is None:
            for data in item.path.glob("*.mcap"):  # complete: never modified
                assert corpus.sha256(copy / data.name) == corpus.sha256(data), item.name
            assert "recovered" not in outcome.out, item.name
            total = sum(item.counts.values()) + sum(item.services.values())
            assert f"{total} messages on {len(item.counts) + len(item.services)} topics" in (
                outcome.out), (item.name, outcome.out)
            meta = (copy / "metadata.yaml").read_text()
            assert "jazzy" not in meta, item.name  # nothing invented
            before = item.path / "metadata.yaml"
            if before.exists() and "ros_distro: rolling" in before.read_text():
                assert "ros_distro: rolling" in meta, item.name  # what was recorded is kept
        else:
            assert f"recovered {item.recoverable} messages" in outcome.out, (item.name,
                                                                            outcome.out)
            assert corpus.run_cli(["info", str(copy)]).rc == 0, item.name
            exported = corpus.run_cli(["export", str(copy), "--csv", str(tmp_path / item.name)])
            assert exported.rc == 0, (item.name, exported.err)
            assert sum(_rows(exported.out).values()) == item.recoverable, item.name


def test_play_plan_skips_service_events_unless_named(tmp_path: Path) -> None:
    from ddmr_formation_ros.bag.player import PlayOptions, make_plan
    from ddmr_formation_ros.bag.reader import open_bag

    path = tmp_path / "services.mcap"
    corpus.write_mcap(path, service=True)
    with open_bag(path) as bag:
        plan = make_plan(bag, PlayOptions(bag=str(path)))
        assert corpus.SERVICE_TOPIC not in {t.source for t in plan.topics}
        assert any("service events not played" in w for w in plan.warnings)
        named = make_plan(bag, PlayOptions(bag=str(path), topics=(corpus.SERVICE_TOPIC,)))
        assert [(t.source, t.count) for t in named.topics] == [(corpus.SERVICE_TOPIC, 10)]


def test_plot(items: list[corpus.Item], digests: dict[str, str], tmp_path: Path) -> None:
    """plot: none of the corpus bags has a robot, so every one is refused in one line (what is
    wrong, reindex only where it helps), and nothing is written."""
    for item in items:
        out = tmp_path / f"plot-{item.name}"
        outcome = corpus.run_cli(["plot", str(item.path), "--out", str(out)])
        assert not outcome.traceback, (item.name, outcome.traceback)
        line = _one_line_error(outcome, item.name)
        if item.readable:
            assert "robot" in line, line
        else:
            assert ("reindex" in line) == (item.recoverable is not None), line
        assert not out.exists() or not any(out.iterdir()), item.name
        assert corpus.sha256(item.path) == digests[item.name], item.name


def test_play_plan(items: list[corpus.Item], digests: dict[str, str]) -> None:
    """play's plan and message stream (no DDS needed): every readable bag plays all its topic
    messages (service events only when named); an unreadable one is a BagError naming it."""
    from ddmr_formation_ros.bag.errors import BagError
    from ddmr_formation_ros.bag.player import PlayOptions, make_plan
    from ddmr_formation_ros.bag.reader import open_bag

    for item in items:
        try:
            with open_bag(item.path) as bag:
                plan = make_plan(bag, PlayOptions(bag=str(item.path)))
                played = sum(1 for _ in plan.messages(bag))
        except BagError as err:
            assert not item.readable, (item.name, err)
            assert item.path.name in str(err), (item.name, err)
            continue
        assert item.readable, item.name
        # raw bytes are played: topics the tools cannot decode are played too
        assert {t.source: t.count for t in plan.topics} == item.counts, item.name
        assert played == sum(item.counts.values()), item.name
        assert corpus.sha256(item.path) == digests[item.name], item.name
