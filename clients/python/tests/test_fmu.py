"""The FMI 3.0 Co-Simulation FMUs of `sph-cosim fmu`, driven by FMPy as any FMI master drives them.

FMPy validates the model description and the archive, simulates with input tables, and its
low-level FMU3Slave calls the C API directly: Get/Set/Serialize FMU state, a parameter out of
range, a guard trip (fmi3Discard), and instantiate/free cycles.
"""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path
from typing import Callable, Dict, Iterator, List, Tuple

import numpy as np
import pytest

import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64
from fmpy.validation import validate_fmu

from sph_cosim import Client

from conftest import TINY, server_binary

FMI_OK, FMI_DISCARD, FMI_ERROR = 0, 2, 3


def build_fmu(out: Path, scene: str, *overrides: str) -> Path:
    args = [str(server_binary()), "fmu", scene, "--out", str(out)]
    for o in overrides:
        args += ["--set", o]
    r = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "FMI 3.0 Co-Simulation" in r.stdout
    return out


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Path]:
    d = tmp_path_factory.mktemp("fmu")
    return {
        "taylor_green": build_fmu(d / "taylor_green.fmu", "taylor_green", *TINY),
        "fish_control": build_fmu(d / "fish_control.fmu", "fish_control", *TINY),
    }


class Slave:
    """One instance through FMPy's FMU3Slave, with the log messages it sent."""

    def __init__(self, path: Path, unzipped: str, name: str = "instance") -> None:
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.log: List[Tuple[int, str, str]] = []

        def logger(_env: object, status: int, category: bytes, message: bytes) -> None:
            self.log.append((status, category.decode(), message.decode()))

        self.fmu = FMU3Slave(
            guid=self.md.guid,
            unzipDirectory=unzipped,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate(logMessage=logger)
        self.time = 0.0

    def start(self) -> "Slave":
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()
        return self

    def set(self, **values: float) -> None:
        self.fmu.setFloat64([self.vr[k] for k in values], list(values.values()))

    def get(self, names: List[str]) -> List[float]:
        return list(self.fmu.getFloat64([self.vr[k] for k in names]))

    def raw_step(self, h: float) -> Tuple[int, float]:
        """fmi3DoStep through the library itself: the status, and lastSuccessfulTime."""
        last = fmi3Float64()
        flags = [fmi3Boolean() for _ in range(3)]
        status = self.fmu.dll.fmi3DoStep(
            self.fmu.component, self.time, h, fmi3Boolean(True), *(ctypes.byref(f) for f in flags), ctypes.byref(last)
        )
        return status, last.value

    def step(self, h: float) -> List[float]:
        status, last = self.raw_step(h)
        assert status == FMI_OK, self.log
        self.time = last
        return self.get(self.outputs)

    def free(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture()
def slave(fmus: Dict[str, Path], tmp_path: Path) -> Iterator[Callable[..., Slave]]:
    made: List[Slave] = []
    unzipped: Dict[str, str] = {}

    def make(scene: str = "taylor_green", name: str = "instance") -> Slave:
        if scene not in unzipped:
            unzipped[scene] = extract(str(fmus[scene]), unzipdir=str(tmp_path / scene))
        s = Slave(fmus[scene], unzipped[scene], name)
        made.append(s)
        return s

    yield make
    for s in made:
        try:
            s.fmu.freeInstance()
        except Exception:  # already freed
            pass


def test_fmpy_finds_no_problems(fmus: Dict[str, Path]) -> None:
    for scene, path in fmus.items():
        assert validate_fmu(str(path)) == [], scene
        md = read_model_description(str(path))
        assert md.fmiVersion == "3.0"
        cs = md.coSimulation
        assert cs.modelIdentifier == f"sph_cosim_{scene}"
        assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
        assert not cs.canReturnEarlyAfterIntermediateUpdate
        assert float(md.defaultExperiment.stopTime) > 0 and float(md.defaultExperiment.stepSize) > 0
        assert [v.name for v in md.modelVariables if v.causality == "independent"] == ["time"]


def test_simulate_fmu_matches_the_same_steps_over_grpc(fmus: Dict[str, Path], client: Client) -> None:
    table = np.array([(0.0, 0.0), (0.04, 2.0), (0.1, -1.0)], dtype=[("time", float), ("force_x", float)])
    outputs = ["kinetic_energy", "max_speed", "max_density_deviation"]
    r = fmpy.simulate_fmu(
        str(fmus["taylor_green"]), stop_time=0.1, output_interval=0.01, input=table, output=outputs + ["force_x"]
    )
    assert len(r) == 11 and r["time"][-1] == pytest.approx(0.1)
    assert len(set(r["force_x"])) > 3, "the input table drove the FMU"
    with client.init(scene="taylor_green", overrides=TINY) as s:
        first = s.get(outputs)
        assert [first[k] for k in outputs] == [r[k][0] for k in outputs]
        for k in range(1, len(r)):
            h = float(r["time"][k] - r["time"][k - 1])
            step = s.step(h, inputs={"force_x": float(r["force_x"][k])})
            assert step.time == r["time"][k]
            for name in outputs:
                # Bit for bit: the same engine, the same communication points.
                assert step.outputs[name] == r[name][k], (k, name)


def test_the_fish_swims_under_a_frequency_schedule(fmus: Dict[str, Path]) -> None:
    schedule = np.array([(0.0, 1.0), (1.0, 1.0), (2.0, 1.4)], dtype=[("time", float), ("fish.frequency", float)])
    r = fmpy.simulate_fmu(
        str(fmus["fish_control"]),
        stop_time=2.0,
        output_interval=0.1,
        input=schedule,
        output=["fish.x", "fish.vx", "fish.frequency"],
    )
    assert r["fish.frequency"][-1] > 1.3
    assert r["fish.x"][-1] > r["fish.x"][0] + 0.02, "forwards (+x) once the body wave is up"
    assert np.all(np.isfinite(r["fish.vx"]))


def test_fmu_state_replays_bit_for_bit_in_place_and_in_a_fresh_instance(slave: Callable[..., Slave]) -> None:
    a = slave("fish_control", "a").start()
    h = 0.05
    for _ in range(4):
        a.step(h)
    state = a.fmu.getFMUState()
    t0 = a.time

    def run(s: Slave) -> List[List[float]]:
        rows = []
        for k in range(6):
            if k == 3:
                s.set(**{"fish.frequency": 1.3})
            rows.append(s.step(h))
        return rows

    first = run(a)
    a.fmu.setFMUState(state)
    a.time = t0
    assert a.get(["fish.frequency"]) == [1.0]
    assert run(a) == first
    blob = a.fmu.serializeFMUState(state)
    a.fmu.freeFMUState(state)

    b = slave("fish_control", "b").start()
    restored = b.fmu.deserializeFMUState(blob)
    b.fmu.setFMUState(restored)
    b.time = t0
    assert run(b) == first
    b.fmu.freeFMUState(restored)


def test_a_state_moves_between_a_server_session_and_the_fmu(slave: Callable[..., Slave], client: Client) -> None:
    a = slave("taylor_green").start()
    with client.init(scene="taylor_green", overrides=TINY) as s:
        s.step(0.01, inputs={"force_x": 1.0})
        state = a.fmu.deserializeFMUState(s.export_state())
        a.fmu.setFMUState(state)
        a.time = s.time
        assert a.get(["force_x", "time"]) == [1.0, s.time]
        r = s.step(0.02)
        assert a.step(0.02) == [r.outputs[k] for k in a.outputs]
        back = a.fmu.getFMUState()
        blob = a.fmu.serializeFMUState(back)
        a.fmu.freeFMUState(back)
        a.fmu.freeFMUState(state)
    with client.import_state(blob) as moved:
        assert moved.time == a.time
        r = moved.step(0.01, inputs={"force_x": -2.0})
        a.set(force_x=-2.0)
        assert a.step(0.01) == [r.outputs[k] for k in a.outputs]


def test_bad_values_and_guard_trips_give_the_standard_status_and_the_instance_steps_on(
    slave: Callable[..., Slave],
) -> None:
    s = slave("taylor_green").start()
    h = 0.01
    s.step(h)
    before = s.get(s.outputs)
    vr = s.vr
    # A parameter out of range: fmi3Error, logged, nothing changed.
    status = s.fmu.dll.fmi3SetFloat64(s.fmu.component, (ctypes.c_uint32 * 1)(vr["nu"]), 1, (ctypes.c_double * 1)(-1.0), 1)
    assert status == FMI_ERROR
    assert any(st == FMI_ERROR and cat == "logStatusError" and "nu" in m for st, cat, m in s.log), s.log
    assert s.get(["nu"]) == [0.01]
    # An output cannot be set; an unknown value reference is an error.
    with pytest.raises(Exception):
        s.set(kinetic_energy=1.0)
    with pytest.raises(Exception):
        s.fmu.getFloat64([9999])
    # A step that breaks a guard (c0 below the flow speed): fmi3Discard at the step's start.
    s.set(c0=0.5, force_x=2.0)
    status, last = s.raw_step(h)
    assert status == FMI_DISCARD
    assert last == s.time
    assert any(st == FMI_DISCARD and cat == "logStatusDiscard" for st, cat, _ in s.log), s.log
    s.set(c0=10.0, force_x=0.0)
    assert s.get(s.outputs) == before
    s.step(h)
    assert s.time == pytest.approx(2 * h)
    # A communication point that is not the FMU's time: fmi3Error, and it steps on.
    s.time += 1.0
    assert s.raw_step(h)[0] == FMI_ERROR
    s.time -= 1.0
    s.step(h)


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


def test_instantiate_free_cycles_leave_memory_flat(fmus: Dict[str, Path], tmp_path: Path) -> None:
    path = build_fmu(tmp_path / "tgv40.fmu", "taylor_green", "resolution.particles=40")
    unzipped = extract(str(path), unzipdir=str(tmp_path / "tgv40"))
    md = read_model_description(str(path))

    def cycle() -> None:
        fmu = FMU3Slave(
            guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="c"
        )
        fmu.instantiate()
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 0.002)
        state = fmu.getFMUState()
        fmu.freeFMUState(state)
        fmu.terminate()
        fmu.freeInstance()

    for _ in range(10):
        cycle()
    warm = rss_bytes()
    for _ in range(90):
        cycle()
    grown = rss_bytes() - warm
    print(f"resident memory: {warm / 1e6:.1f} MB after 10 cycles, {grown / 1e6:+.2f} MB over the next 90")
    # An instance of these 1600 particles left unfreed holds about 3 MB: 90 of them would be 270 MB.
    assert grown < 8e6, f"resident memory grew by {grown / 1e6:.1f} MB over 90 cycles"
