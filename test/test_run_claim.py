"""One graph run per ROS domain (issue #23 point 4), in this process: a run's claim of its domain
and namespace (``run.claim``) is taken at once or refused at once naming the run that holds it;
a claim whose holder ended (kill -9 included) is free and taken over; ``legfoot replay`` on a
claimed domain is refused before it joins the domain or starts a node (exit 2, one line)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from legfoot_ros.run.claim import CLAIM_DIR_ENV, RunClaimedError, claim_domain, claim_path
from legfoot_ros.run.runner import DOMAIN_CHOICES, NODE_ROLES, claim_run

ROOT = Path(__file__).resolve().parents[1]
NS = "/legfoot"


def test_a_second_claim_of_a_domain_is_refused_naming_the_first(tmp_path):
    """Two runs of the whole graph on one domain and namespace: the first holds it, the second is
    refused (a refusal: exit status 2) with the first's pid, --out and the domain in its message;
    once the first ends the domain is free."""
    first = claim_domain(47, NS, NODE_ROLES, out=tmp_path / "a", prog="legfoot replay", directory=tmp_path)
    with pytest.raises(RunClaimedError) as refused:
        claim_domain(47, NS, NODE_ROLES, out=tmp_path / "b", prog="legfoot replay", directory=tmp_path)
    text = str(refused.value)
    assert f"pid {os.getpid()}" in text and str(tmp_path / "a") in text and "ROS domain 47" in text
    assert str(tmp_path / "b") not in text and refused.value.refused is True
    first.release()
    second = claim_domain(47, NS, NODE_ROLES, out=tmp_path / "b", directory=tmp_path)
    assert second.stale == []  # the first freed its claim: nothing to take over
    second.release()


def test_other_domains_namespaces_and_roles_are_free(tmp_path):
    """A claim covers its domain, namespace and roles only: another domain or namespace is free;
    the hosts of one split graph (``--nodes``) claim their own roles of one domain side by side,
    and a role one of them holds is refused to a whole graph."""
    with claim_domain(47, NS, NODE_ROLES, directory=tmp_path):
        claim_domain(48, NS, NODE_ROLES, directory=tmp_path).release()
        claim_domain(47, "/lab2", NODE_ROLES, directory=tmp_path).release()
    with claim_domain(0, NS, ("source",), directory=tmp_path), \
            claim_domain(0, NS, ("filter", "dynamics", "recorder"), directory=tmp_path):
        with pytest.raises(RunClaimedError):
            claim_domain(0, NS, NODE_ROLES, directory=tmp_path)
        with pytest.raises(RunClaimedError):
            claim_domain(0, NS, ("dynamics",), directory=tmp_path)
    claim_domain(0, NS, NODE_ROLES, directory=tmp_path).release()  # all or none: nothing was left held


_HOLDER = """
import sys, time
from pathlib import Path
from legfoot_ros.run.claim import claim_domain
claim = claim_domain(int(sys.argv[1]), "/legfoot", ("source", "filter", "dynamics", "recorder"), out=sys.argv[2],
                     prog="legfoot replay", directory=Path(sys.argv[3]))
print("held", flush=True)
time.sleep(60)
"""


def test_a_claim_of_a_killed_run_is_taken_over_and_said(tmp_path):
    """Another process holds the domain: refused, naming that process's pid and --out. Killed
    with SIGKILL (nothing of it ran to free the claim), its claim is free at once; the next claim
    takes it over and says whose it was."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, "49", str(tmp_path / "theirs"), str(tmp_path)],
                              stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(RunClaimedError) as refused:
            claim_domain(49, NS, NODE_ROLES, out=tmp_path / "mine", directory=tmp_path)
        assert f"pid {holder.pid} (legfoot replay --out {tmp_path / 'theirs'}" in str(refused.value)
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=10)
    with claim_domain(49, NS, NODE_ROLES, out=tmp_path / "mine", directory=tmp_path) as claim:
        assert [h["pid"] for h in claim.stale] == [holder.pid]
        line, = claim.stale_lines()
        assert f"pid {holder.pid}" in line and "ROS domain 49" in line


def test_a_stale_record_of_a_dead_pid_is_taken_over(tmp_path):
    """A lock file naming a pid that is not running (left by a run that died; its lock went with
    it) does not hold the domain: taken over, and said."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    record = f'{{"pid": {dead.pid}, "out": "/old/run", "prog": "legfoot live", "since": 0}}'
    for role in NODE_ROLES:
        claim_path(tmp_path, 50, NS, role).write_text(record)
    with claim_domain(50, NS, NODE_ROLES, directory=tmp_path) as claim:
        assert [h["pid"] for h in claim.stale] == [dead.pid]
        assert "legfoot live --out /old/run" in claim.stale_lines()[0]
    assert all(claim_path(tmp_path, 50, NS, r).read_text() == "" for r in NODE_ROLES)  # freed: names no run


def test_a_whole_graph_without_a_domain_takes_the_next_free_one(tmp_path):
    """``ROS_DOMAIN_ID`` unset: the graph's domain is the pid's (``pid % 200``) unless another run
    of this machine has claimed it, then the next free one; set, it is that one or refused; a split
    graph keeps ROS's default domain 0."""
    first = claim_run({}, False, NS, NODE_ROLES, None, "legfoot replay", directory=tmp_path)
    second = claim_run({}, False, NS, NODE_ROLES, None, "legfoot replay", directory=tmp_path)
    try:
        assert first.domain == os.getpid() % DOMAIN_CHOICES
        assert second.domain == (first.domain + 1) % DOMAIN_CHOICES
        assert second.environ({"A": "1"}) == {"A": "1", "ROS_DOMAIN_ID": str(second.domain)}
        with pytest.raises(RunClaimedError):
            claim_run({"ROS_DOMAIN_ID": str(first.domain)}, False, NS, NODE_ROLES, None, "x", directory=tmp_path)
    finally:
        first.release()
        second.release()
    # after them: one of the two holds domain 0 when this pid % 200 is 199 or 0 (seen on CI)
    with claim_run({}, True, NS, ("source",), None, "x", directory=tmp_path) as split:
        assert split.domain == 0


def test_replay_on_a_claimed_domain_is_refused_at_once(tmp_path, monkeypatch, legfoot):
    """`legfoot replay` on a domain another run holds: exit 2 and one line naming that run's pid
    and --out and the domain, before anything of the run is made (no DIR/logs, no node), within
    a second or two (today it starts its nodes and finds the other run only afterwards)."""
    monkeypatch.setenv(CLAIM_DIR_ENV, str(tmp_path / "claims"))
    monkeypatch.setenv("ROS_DOMAIN_ID", "51")
    (tmp_path / "claims").mkdir()
    out = tmp_path / "run"
    with claim_domain(51, NS, NODE_ROLES, out=tmp_path / "first", prog="legfoot replay",
                      directory=tmp_path / "claims"):
        t0 = time.monotonic()
        r = legfoot("replay", ROOT / "bags" / "synthetic_walk", "--markers", "legfoot_synthetic", "--static",
                    ROOT / "bags" / "synthetic_static.tsv", "--out", out, "--no-rrd")
        took = time.monotonic() - t0
    assert r.code == 2, r.err
    line, = r.err.strip().splitlines()
    assert line.startswith("legfoot replay: refused: ") and "ROS domain 51" in line
    assert f"pid {os.getpid()}" in line and f"--out {tmp_path / 'first'}" in line
    assert not (out / "logs").exists() and took < 5.0


def test_replay_beside_the_nodes_of_another_run_is_refused_before_it_plays(tmp_path, monkeypatch, capfd):
    """A filter node of another run alive on the domain (in the graph's namespace; this run's
    graph has none: the dynamics node filters; here in this process) and no claim of it on this
    machine: `legfoot replay` finds it through ROS before it starts a node, and ends with exit 1
    and one line naming the node, the domain and what to do."""
    from inprocess import Nodes
    from legfoot_ros.cli import main
    from legfoot_ros.nodes.filter import FilterNode
    from support import ros_domain

    domain = ros_domain()
    monkeypatch.setenv(CLAIM_DIR_ENV, str(tmp_path / "claims"))
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    out = tmp_path / "run"
    with Nodes(domain_id=domain) as nodes:
        nodes.add(FilterNode, plates=2, namespace=NS)
        nodes.spin_for(0.5)
        capfd.readouterr()  # the executor's lines (capfd: the EventsExecutor needs a real stderr)
        code = main(["replay", str(ROOT / "bags" / "synthetic_walk"), "--markers", "legfoot_synthetic", "--static",
                     str(ROOT / "bags" / "synthetic_static.tsv"), "--out", str(out), "--no-rrd"])
        err = capfd.readouterr().err
    assert code == 1, err
    line, = [ln for ln in err.strip().splitlines() if ln.startswith("legfoot replay: ")][-1:]
    assert "filter" in line and f"ROS domain {domain}" in line and "ROS_DOMAIN_ID=" in line, err
    assert "Traceback" not in err
    pids = out / "logs" / "pids.json"
    assert not pids.exists() or "source" not in pids.read_text()  # nothing played
