"""Sessions across a local two-node Ray cluster (`sph_cosim.cluster`), loopback only: the servers'
actors land on both nodes, rollouts placed on both equal the same rollouts on one server bit for
bit, a session moved between nodes mid-episode continues bit for bit, a vector environment spans
both servers, and no socket of the run touches an address other than 127.0.0.1."""

from __future__ import annotations

import os
import socket
from typing import Iterator, List, Set, Tuple

import numpy as np
import pytest

from sph_cosim.cluster import ServerPool, rollout, use_loopback
from sph_cosim.envs import FishSwimVectorEnv

from conftest import TINY, server_binary

Address = Tuple[str, int]


def ours() -> Set[str]:
    """Socket inodes of this test process and of every Ray or sph-cosim process."""
    inodes: Set[str] = set()
    me = str(os.getpid())
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmd = open(f"/proc/{pid}/cmdline", "rb").read().replace(b"\0", b" ").decode(errors="replace")
            if pid != me and not any(k in cmd for k in ("ray", "gcs_server", "raylet", "sph-cosim")):
                continue
            for fd in os.listdir(f"/proc/{pid}/fd"):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            continue
    return inodes


def tcp_sockets() -> Set[Tuple[Address, Address, str]]:
    """The TCP sockets (from /proc/net/tcp{,6}) of this process and of the Ray and sph-cosim
    processes, and any connection in TIME_WAIT or SYN_SENT to the cloud metadata address (what Ray's
    usage module asks, from a process that is gone by the time it is listed)."""
    mine = ours()
    out = set()
    for path, family in (("/proc/net/tcp", socket.AF_INET), ("/proc/net/tcp6", socket.AF_INET6)):
        try:
            rows = open(path).read().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            f = row.split()

            def addr(field: str) -> Address:
                ip, port = field.split(":")
                raw = bytes.fromhex(ip)
                if family == socket.AF_INET:
                    text = socket.inet_ntop(family, raw[::-1])
                else:
                    text = socket.inet_ntop(family, b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4)))
                return text, int(port, 16)

            local, remote, state, inode = addr(f[1]), addr(f[2]), f[3], f[9]
            if inode in mine or remote[0].endswith("169.254.169.254"):
                out.add((local, remote, state))
    return out


def loopback(ip: str, unconnected_ok: bool = False) -> bool:
    if ip.startswith("127.") or ip.startswith("::ffff:127.") or ip == "::1":
        return True
    return unconnected_ok and ip in ("0.0.0.0", "::")


@pytest.fixture(scope="module")
def cluster() -> Iterator[Tuple[ServerPool, Set]]:
    use_loopback()  # before Ray is imported: it reads the variables then
    before = tcp_sockets()
    import ray
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    c.add_node(num_cpus=1)
    ray.init(address=c.address, log_to_driver=False)
    c.wait_for_nodes()
    pool = ServerPool(2, binary=str(server_binary()))
    seen: Set = set()
    yield pool, seen
    seen |= tcp_sockets()
    pool.close()
    ray.shutdown()
    c.shutdown()
    seen |= tcp_sockets()
    new = seen - before
    # A listener has remote 0.0.0.0:0; everything else must be 127.0.0.1 at both ends.
    off = [s for s in new if not loopback(s[0][0]) or not loopback(s[1][0], unconnected_ok=s[2] == "0A")]
    assert not off, f"sockets off loopback: {off}"
    assert new, "the socket listing saw the cluster's sockets"


def schedule(force: float, steps: int = 4) -> List[dict]:
    return [{"force_x": force * (1 if k % 2 else -1)} for k in range(steps)]


def test_the_servers_land_on_both_nodes_and_listen_on_loopback(cluster) -> None:
    pool, _ = cluster
    assert len(set(pool.nodes)) == 2, pool.nodes
    assert all(a.startswith("127.0.0.1:") for a in pool.addresses)


def test_rollouts_on_both_nodes_equal_the_same_rollouts_on_one_server(cluster) -> None:
    import ray

    pool, seen = cluster
    remote = ray.remote(num_cpus=0)(rollout)
    forces = [0.5, 1.0, 1.5, 2.0]
    placed = ray.get(
        [remote.remote(pool.addresses[k % 2], "taylor_green", schedule(f), TINY) for k, f in enumerate(forces)]
    )
    seen |= tcp_sockets()
    single = [rollout(pool.addresses[0], "taylor_green", schedule(f), TINY) for f in forces]
    assert placed == single


def test_a_session_moved_between_nodes_mid_episode_continues_bit_for_bit(cluster) -> None:
    pool, seen = cluster
    stay = pool.init(server=0, scene="taylor_green", overrides=TINY)
    move = pool.init(server=0, scene="taylor_green", overrides=TINY)
    h = stay.suggested_step
    for k in range(3):
        assert stay.step(h, inputs={"force_x": 1.0}).outputs == move.step(h, inputs={"force_x": 1.0}).outputs
    move = pool.move(move, 1)
    assert pool.server_of(move) == 1 and move.time == stay.time
    for k in range(3):
        assert stay.step(h, inputs={"force_x": -1.0}).outputs == move.step(h, inputs={"force_x": -1.0}).outputs
    results = pool.step_many([(stay, h, None), (move, h, None)])
    assert results[0].outputs == results[1].outputs
    seen |= tcp_sockets()
    stay.close()
    move.close()


def test_a_vector_environment_spans_both_servers(cluster) -> None:
    pool, seen = cluster
    kw = dict(overrides=["resolution.particles=12"], max_episode_steps=3)
    spread = FishSwimVectorEnv(4, addresses=pool.addresses, **kw)
    one = FishSwimVectorEnv(4, address=pool.addresses[0], **kw)
    try:
        assert {e._client.address for e in spread.envs} == set(pool.addresses)
        a, _ = spread.reset(seed=0)
        b, _ = one.reset(seed=0)
        assert a.tobytes() == b.tobytes()
        actions = np.tile(spread.envs[0].initial_action, (4, 1))
        for _ in range(2):
            ra = spread.step(actions)
            rb = one.step(actions)
            assert ra[0].tobytes() == rb[0].tobytes() and list(ra[1]) == list(rb[1])
        seen |= tcp_sockets()
    finally:
        spread.close()
        one.close()


def test_the_ray_rollouts_example_runs(tmp_path) -> None:
    import subprocess
    import sys

    from conftest import REPO

    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(server_binary().parent), env.get("PATH", "")])
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "clients" / "python"), env.get("PYTHONPATH", "")])
    r = subprocess.run(
        [sys.executable, str(REPO / "clients/python/examples/ray_rollouts.py"), "--rollouts", "2", "--servers", "2",
         "--periods", "0.5", "--resolution", "12"],
        capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "2 rollouts of 0.5 periods on 2 servers" in r.stdout, r.stdout
