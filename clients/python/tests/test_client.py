"""The Python client against the real server: lifecycle, errors, snapshots, fields, auth."""

from __future__ import annotations

import concurrent.futures
from pathlib import Path

import numpy as np
import pytest

import sph_cosim
from sph_cosim import (
    Client,
    FailedPrecondition,
    InvalidArgument,
    NotFound,
    ResourceExhausted,
    StepDiscarded,
    Unauthenticated,
)

from conftest import TINY, Server


def tiny(client: Client, **kw):  # type: ignore[no-untyped-def]
    return client.init(scene="taylor_green", overrides=TINY, **kw)


def test_health_and_scenes(client: Client) -> None:
    assert client.health() == "SERVING"
    assert client.health("sph_cosim.v1.CoSimulation") == "SERVING"
    scenes = {s.name: s.description for s in client.list_scenes()}
    assert "taylor_green" in scenes and "elliptical_drop" in scenes
    assert all(scenes.values())


def test_lifecycle(client: Client) -> None:
    with tiny(client, parameters={"nu": 0.02}) as s:
        assert s.fluid_particles == 144
        assert s.time == 0.0
        assert {"time", "kinetic_energy", "max_speed", "max_density_deviation"} <= set(s.names("output"))
        assert s.variable("nu").start == 0.02
        assert s.variable("force_x").causality == "input"
        assert "particle_shifting" in s.passes
        h = s.suggested_step
        energies = []
        for k in range(3):
            r = s.step(h, inputs={"force_x": 0.1 * k})
            assert r.time == pytest.approx((k + 1) * h, rel=1e-15)
            assert s.time == r.time
            assert r.outputs["time"] == r.time
            assert r.substeps >= 1 and r.wall_seconds > 0
            assert r.diagnostics.guard == ""
            assert 0 < r.diagnostics.max_speed_over_c0 < 0.2
            assert r.bodies == []
            energies.append(r.outputs["kinetic_energy"])
        assert energies[1] < energies[0]
        values = s.get()
        assert values["force_x"] == pytest.approx(0.2)
        assert s.get(["time"]) == {"time": s.time}
        s.set({"nu": 0.01, "force_y": -0.5})
        assert s.get(["nu", "force_y"]) == {"nu": 0.01, "force_y": -0.5}
        assert s.forces() == []
        f = s.fields()
        assert set(f) == set(sph_cosim.FIELD_NAMES)
        assert all(len(a) == 144 for a in f.values())
        assert f["kind"].dtype == np.uint32 and not f["kind"].any()
        assert np.all((f["x"] >= 0) & (f["x"] <= 1))
        assert np.allclose(f["density"], 1.0, atol=0.05)
        some = s.fields(["u", "pressure"], stride=3)
        assert set(some) == {"u", "pressure"} and len(some["u"]) == 48
        np.testing.assert_array_equal(some["u"], f["u"][::3])


def test_lifecycle_ends_with_not_found(client: Client) -> None:
    s = tiny(client)
    s.close()
    with pytest.raises(NotFound):
        s.step(0.01)
    s.close()  # closing twice is fine


def test_bad_requests_raise_typed_errors_and_change_nothing(client: Client) -> None:
    with tiny(client) as s:
        s.step(s.suggested_step)
        before = s.export_state()
        t = s.time
        s.time = 0.0
        with pytest.raises(FailedPrecondition, match="current_time"):
            s.step(s.suggested_step)
        s.time = t
        for bad in (0.0, -1.0, float("nan"), float("inf")):
            with pytest.raises(InvalidArgument, match="step_size"):
                s.step(bad)
        with pytest.raises(InvalidArgument, match="outside"):
            s.step(0.01, inputs={"force_x": 1e9})
        with pytest.raises(InvalidArgument, match="not finite"):
            s.step(0.01, inputs={"force_x": float("nan")})
        with pytest.raises(InvalidArgument, match="not an input"):
            s.step(0.01, inputs={"nu": 0.02})
        with pytest.raises(InvalidArgument, match="output"):
            s.set({"kinetic_energy": 1.0})
        with pytest.raises(KeyError):
            s.set({"no_such_variable": 1.0})
        with pytest.raises(InvalidArgument, match="vorticity"):
            s.fields(["vorticity"])
        with pytest.raises(NotFound):
            s.restore("state-424242")
        assert s.export_state() == before
        assert s.time == t
    with pytest.raises(InvalidArgument, match="exactly one"):
        client.init()
    with pytest.raises(InvalidArgument, match="no_such_scene"):
        client.init(scene="no_such_scene")
    with pytest.raises(InvalidArgument, match="reynolds"):
        tiny(client, parameters={"reynolds": 100.0})
    with pytest.raises(InvalidArgument, match="colour"):
        toml = (Path(__file__).resolve().parents[3] / "cases" / "taylor_green.toml").read_text()
        client.init(scene_toml=toml.replace("[fluid]", "[fluid]\ncolour = 1"))
    with pytest.raises(InvalidArgument):
        client.import_state(b"not a state")
    with pytest.raises(ResourceExhausted):
        with tiny(client) as s:
            s.step(1.0e6)


def test_discard_rolls_back_and_the_session_steps_on(client: Client) -> None:
    with tiny(client) as s:
        h = s.suggested_step
        s.step(h)
        before = s.export_state()
        t = s.time
        s.set({"c0": 0.5})  # below the flow speed: the |u| < c0 guard trips
        with pytest.raises(StepDiscarded) as info:
            s.step(h, inputs={"force_x": 2.0})
        assert info.value.time == t and s.time == t
        assert info.value.diagnostics.guard
        assert "speed" in info.value.message
        s.set({"c0": 10.0})
        assert s.export_state() == before
        r = s.step(h)
        assert r.time == t + h


def test_save_restore_and_export_import_repeat_exactly(client: Client, server: Server) -> None:
    with tiny(client) as s:
        h = s.suggested_step
        s.step(h, inputs={"force_x": 1.0})
        state_id = s.save()
        blob = s.export_state()
        first = s.step(h, inputs={"force_x": -1.0})
        second = s.step(h)
        assert s.restore(state_id) == first.time - h
        again = s.step(h, inputs={"force_x": -1.0})
        assert again.outputs == first.outputs
        assert s.step(h).outputs == second.outputs
    # On a fresh server process.
    other = Server()
    try:
        with Client(other.address) as c2, c2.import_state(blob) as moved:
            assert moved.time == first.time - h
            assert moved.fluid_particles == 144 and moved.passes and moved.suggested_step > 0
            assert moved.variable("force_x").value_reference == s.variable("force_x").value_reference
            assert moved.step(h, inputs={"force_x": -1.0}).outputs == first.outputs
            assert moved.step(h).outputs == second.outputs
    finally:
        assert other.stop() == 0


def test_free_state_and_reset(client: Client) -> None:
    with tiny(client) as s:
        h = s.suggested_step
        first = s.step(h, inputs={"force_x": 1.0})
        a, b = s.save(), s.save()
        assert s.free_state(a) == 1
        with pytest.raises(NotFound):
            s.free_state(a)
        with pytest.raises(NotFound):
            s.restore(a)
        s.set({"nu": 0.03})
        assert s.reset() == 0.0 and s.time == 0.0
        assert s.step(h, inputs={"force_x": 1.0}).outputs == first.outputs
        assert s.restore(b) == first.time


def test_concurrent_sessions_match_sequential(client: Client) -> None:
    def run(k: int) -> list:
        with tiny(client) as s:
            return [s.step(s.suggested_step, inputs={"force_y": 0.3 * k}).outputs for _ in range(3)]

    sequential = [run(k) for k in range(4)]
    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        concurrent_ = list(pool.map(run, range(4)))
    assert concurrent_ == sequential
    assert sequential[0] != sequential[1]


def test_token_auth(tmp_path: Path) -> None:
    token = tmp_path / "token"
    token.write_text("py-s3cret\n")
    srv = Server(["--token-file", str(token)])
    try:
        with Client(srv.address) as anonymous:
            with pytest.raises(Unauthenticated):
                anonymous.list_scenes()
        with Client(srv.address, token="wrong") as wrong:
            with pytest.raises(Unauthenticated):
                wrong.list_scenes()
        with Client(srv.address, token="py-s3cret") as ok:
            assert ok.list_scenes()
            assert ok.health() == "SERVING"
    finally:
        assert srv.stop() == 0


def test_a_timed_out_step_is_undone(client: Client) -> None:
    with tiny(client) as s:
        before = s.export_state()
        client.timeout = 0.3
        try:
            with pytest.raises(sph_cosim.DeadlineExceeded):
                s.step(1000.0)  # tens of thousands of sub-steps
        finally:
            client.timeout = 60
        assert s.export_state() == before
        assert s.step(s.suggested_step).time == s.suggested_step


def test_the_example_runs(server: Server) -> None:
    import subprocess
    import sys

    example = Path(__file__).resolve().parents[1] / "examples" / "energy_control.py"
    out = subprocess.run(
        [sys.executable, str(example), "--address", server.address, "--steps", "12", "--resolution", "12"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "final E/E0" in out.stdout


def test_step_many_equals_single_steps_and_keeps_entries_apart(client: Client) -> None:
    batch = [tiny(client) for _ in range(3)]
    single = [tiny(client) for _ in range(3)]
    try:
        h = batch[0].suggested_step
        for s in (batch[2], single[2]):
            s.set({"c0": 0.5})  # below the flow speed: this pair's steps are discarded
        inputs = [{"force_x": 1.0}, {"force_x": -2.0}, {"force_x": 2.0}]
        for _ in range(3):
            results = client.step_many([(s, h, i) for s, i in zip(batch, inputs)])
            assert len(results) == 3
            for k, (r, s, i) in enumerate(zip(results, single, inputs)):
                if k == 2:
                    assert isinstance(r, StepDiscarded) and batch[2].time == 0.0
                    with pytest.raises(StepDiscarded):
                        s.step(h, inputs=i)
                    continue
                assert r.outputs == s.step(h, inputs=i).outputs
                assert batch[k].time == s.time
        # A refused entry is returned, not raised, and leaves the others alone.
        gone = tiny(client)
        gone.close()
        out = client.step_many([(batch[0], h, None), (gone, h, None)])
        assert out[0].time == batch[0].time
        assert isinstance(out[1], NotFound)
    finally:
        for s in batch + single:
            s.close()


def test_json_logs_give_one_line_per_request_with_method_session_code_and_time() -> None:
    import json

    srv = Server(extra=["--log-format", "json"])
    try:
        with Client(srv.address) as c:
            with tiny(c) as s:
                s.step(s.suggested_step)
                with pytest.raises(InvalidArgument):
                    s.step(-1.0)
                sid = s.id
    finally:
        assert srv.stop() == 0
    srv.log.seek(0)
    lines = [json.loads(line) for line in srv.log.read().splitlines() if line.strip()]
    requests = [x for x in lines if x["fields"].get("message") == "request"]
    assert [r["span"]["method"] for r in requests] == ["Init", "Step", "Step", "Terminate"]
    assert [r["fields"]["code"] for r in requests] == ["OK", "OK", "InvalidArgument", "OK"]
    assert all(r["span"]["session"] == sid for r in requests[1:])
    assert all(r["fields"]["elapsed_ms"] >= 0 for r in requests)
    assert any(x["fields"].get("message") == "init" and x["fields"]["session"] == sid for x in lines)


def test_the_metrics_endpoint_counts_calls_errors_sessions_particles_and_step_times() -> None:
    import re
    import urllib.request

    srv = Server(extra=["--metrics-addr", "127.0.0.1:0"])
    try:
        assert srv.proc.stdout is not None
        line = srv.proc.stdout.readline()
        assert line.startswith("METRICS http://127.0.0.1:"), line
        url = line.split()[1]

        def scrape() -> str:
            with urllib.request.urlopen(url, timeout=10) as r:
                assert r.status == 200
                return r.read().decode()

        with Client(srv.address) as c:
            with tiny(c) as s:
                s.step(s.suggested_step)
                s.step(s.suggested_step)
                with pytest.raises(InvalidArgument):
                    s.step(-1.0)
                text = scrape()
                assert re.search(r'^sph_cosim_calls_total\{method="Step"\} 3$', text, re.M), text
                assert re.search(r'^sph_cosim_errors_total\{code="InvalidArgument",method="Step"\} 1$', text, re.M), text
                assert re.search(r"^sph_cosim_sessions 1$", text, re.M), text
                assert re.search(r"^sph_cosim_fluid_particles 144$", text, re.M), text
                assert re.search(r'^sph_cosim_step_seconds_count\{method="Step"\} 3$', text, re.M), text
        assert re.search(r"^sph_cosim_sessions 0$", scrape(), re.M)
    finally:
        assert srv.stop() == 0


def test_tls_with_a_certificate_made_here_and_plaintext_or_wrong_ca_clients_refused(tmp_path) -> None:
    import trustme

    from sph_cosim import Unavailable

    ca = trustme.CA()
    cert = ca.issue_cert("127.0.0.1")
    cert_file, key_file = tmp_path / "server.pem", tmp_path / "server.key"
    cert.private_key_pem.write_to_path(str(key_file))
    cert.cert_chain_pems[0].write_to_path(str(cert_file))
    srv = Server(extra=["--tls-cert", str(cert_file), "--tls-key", str(key_file)])
    try:
        with Client(srv.address, root_certificates=ca.cert_pem.bytes(), timeout=30) as c:
            assert c.health() == "SERVING"
            with tiny(c) as s:
                assert s.step(s.suggested_step).time > 0
        with Client(srv.address, timeout=3) as plain, pytest.raises(Unavailable):
            plain.health()
        other = trustme.CA()
        with Client(srv.address, root_certificates=other.cert_pem.bytes(), timeout=3) as wrong:
            with pytest.raises(Unavailable):
                wrong.health()
    finally:
        assert srv.stop() == 0
    # A key that does not belong: refused before listening, with the reason.
    bad = tmp_path / "bad.key"
    bad.write_text("not a key")
    import subprocess

    from conftest import server_binary

    r = subprocess.run(
        [str(server_binary()), "serve", "--addr", "127.0.0.1:0", "--tls-cert", str(cert_file), "--tls-key", str(bad)],
        capture_output=True, text=True, timeout=30,
    )
    assert r.returncode != 0 and "LISTENING" not in r.stdout
    assert "--tls-cert/--tls-key" in r.stderr, r.stderr


def test_a_token_in_plaintext_off_loopback_warns() -> None:
    with pytest.warns(UserWarning, match="plaintext"):
        Client("192.0.2.1:50051", token="t0ken").close()  # a documentation address; no call is made
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Client("127.0.0.1:50051", token="t0ken").close()


def test_a_refined_scene_steps_and_comes_back_bit_for_bit(client: Client) -> None:
    """A scene with a refinement box: every level's owners as fields, and Save/Restore and
    Export/Import through the particles that split and leave their levels."""
    box = "refinement=[{ min = [0.4, 0.4], max = [1.2, 0.6] }]"
    with client.init(scene="vortex_advection", overrides=["resolution.particles=20", box]) as s:
        assert "refinement_step" in s.passes
        for _ in range(3):
            s.step(0.05)
        f = s.fields(["x", "y", "pressure", "level"])
        assert len(f["x"]) > 0 and np.isfinite(f["pressure"]).all()
        # Every level's owners, the finest first.
        assert set(np.unique(f["level"])) == {0, 1} and np.all(np.diff(f["level"].astype(int)) >= 0)
        state = s.save()
        exported = s.export_state()
        first = [s.step(0.05).outputs for _ in range(2)]
        s.restore(state)
        assert [s.step(0.05).outputs for _ in range(2)] == first
        with client.import_state(exported) as again:
            assert [again.step(0.05).outputs for _ in range(2)] == first
        assert s.render_png(320)[1:4] == b"PNG"
