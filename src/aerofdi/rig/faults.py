"""The sensor fault injector: one pure function of a reading and a fault, reusable on any recording.

A fault is an overlay on the measured signal: either the reading is pinned (short circuit to the
measuring range's minimum, open circuit to its maximum) or it deviates relatively, y(1 + rel(t)):
`bias` a constant, `drift` a ramp from 0 to its amplitude at the end of the interval, `spike` sparse
random pulses, `periodic` a sine up to 10 Hz. A `stuck` reading is held: it freezes at its value at
the first sample of the interval, noise included, and stays there without noise (`hold_reading`). The
virtual rig applies the overlay inside the closed loop (the controller reads the faulty value); on
recorded data it is applied open-loop.

Two more kinds, `UNTRAINED_KINDS`, are injected only by the blind benchmark campaign, never in
training: `noise_burst`, extra white noise of rms `amplitude` relative to the reading (interference, a
broken shield or ground, a loose connector's contact noise), and `intermittent`, an intermittent contact
(fretting connector, cracked joint, chafed lead): the reading jumps by `sign * amplitude` of itself for
random dropouts of 0.2-1 s and returns between them. Both are relative overlays drawn in advance, so the
closed-loop simulator applies them as it does the trained kinds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from aerofdi.channels import FAULT_TYPES, NORMAL, SENSORS
from aerofdi.config import ContractParams, FaultParams

# Kinds no model is trained on (FAULT_TYPES are the trained classes): the benchmark's unknown faults.
UNTRAINED_KINDS: tuple[str, ...] = ("noise_burst", "intermittent")
INTERMITTENT_ON_S = (0.2, 1.0)  # a dropout lasts this long, uniform
INTERMITTENT_OFF_S = (0.5, 3.0)  # and the contact holds this long between dropouts


@dataclass(frozen=True)
class FaultEvent:
    """One fault on one sensor: type, interval, amplitude, sign, and (periodic) frequency."""

    sensor: str
    kind: str
    onset_s: float
    duration_s: float
    amplitude: float = 0.0  # relative to the reading; unused for short and open circuit and stuck
    sign: int = 1
    frequency_hz: float = 0.0  # periodic only
    seed: int = 0  # spike positions, periodic phase, burst noise and dropouts

    def __post_init__(self) -> None:
        if self.sensor not in SENSORS or self.kind not in FAULT_TYPES + UNTRAINED_KINDS:
            raise ValueError(f"unknown fault {self.kind!r} on {self.sensor!r}")

    @property
    def end_s(self) -> float:
        return self.onset_s + self.duration_s

    def to_dict(self) -> dict:
        return asdict(self)


def draw_fault(
    sensor: str,
    kind: str,
    onset_s: float,
    duration_s: float,
    sign: int,
    faults: FaultParams,
    rng: np.random.Generator,
) -> FaultEvent:
    """A randomised realisation of one fault type with amplitudes from the params."""
    amplitude = {
        "bias": faults.bias,
        "drift": faults.drift,
        "spike": faults.spike,
        "periodic": faults.periodic,
    }.get(kind)
    return FaultEvent(
        sensor=sensor,
        kind=kind,
        onset_s=onset_s,
        duration_s=duration_s,
        amplitude=amplitude.draw(rng) if amplitude else 0.0,
        sign=sign,
        frequency_hz=faults.periodic_hz.draw(rng) if kind == "periodic" else 0.0,
        seed=int(rng.integers(2**31)),
    )


@dataclass
class Overlay:
    """Per-sample fault overlay of one recording: relative deviation, pinned values (NaN: not pinned), holds."""

    relative: np.ndarray  # (T, 6)
    pinned: np.ndarray  # (T, 6)
    labels: np.ndarray  # (T, 6) of str
    held: np.ndarray  # (T, 6) of bool: the reading stays at its value where the hold began

    @classmethod
    def healthy(cls, n: int) -> Overlay:
        return cls(
            relative=np.zeros((n, len(SENSORS))),
            pinned=np.full((n, len(SENSORS)), np.nan),
            labels=np.full((n, len(SENSORS)), NORMAL, dtype=object),
            held=np.zeros((n, len(SENSORS)), bool),
        )


def fault_overlay(
    events: list[FaultEvent], time: np.ndarray, contract: ContractParams, spike_rate: float
) -> Overlay:
    """The overlay of a list of faults on a time base (faults of one sensor must not overlap)."""
    overlay = Overlay.healthy(len(time))
    for event in events:
        j = SENSORS.index(event.sensor)
        inside = (time >= event.onset_s) & (time < event.end_s)
        if np.any(overlay.labels[inside, j] != NORMAL):
            raise ValueError(f"faults overlap on {event.sensor} at {event.onset_s} s")
        overlay.labels[inside, j] = event.kind
        rng = np.random.default_rng(event.seed)
        elapsed = time[inside] - event.onset_s
        if event.kind == "short_circuit":
            overlay.pinned[inside, j] = contract.sensor_range[event.sensor].min
        elif event.kind == "open_circuit":
            overlay.pinned[inside, j] = contract.sensor_range[event.sensor].max
        elif event.kind == "bias":
            overlay.relative[inside, j] = event.sign * event.amplitude
        elif event.kind == "drift":
            overlay.relative[inside, j] = event.sign * event.amplitude * elapsed / event.duration_s
        elif event.kind == "spike":
            hits = rng.random(elapsed.size) < spike_rate
            size = event.amplitude * rng.uniform(0.5, 1.0, elapsed.size)
            overlay.relative[inside, j] = np.where(hits, event.sign * size, 0.0)
        elif event.kind == "periodic":
            phase = rng.uniform(0, 2 * np.pi)
            wave = np.sin(2 * np.pi * event.frequency_hz * elapsed + phase)
            overlay.relative[inside, j] = event.sign * event.amplitude * wave
        elif event.kind == "stuck":
            overlay.held[inside, j] = True
        elif event.kind == "noise_burst":
            overlay.relative[inside, j] = event.amplitude * rng.standard_normal(elapsed.size)
        elif event.kind == "intermittent":
            dropped = _dropouts(elapsed, rng)
            overlay.relative[inside, j] = np.where(dropped, event.sign * event.amplitude, 0.0)
    return overlay


def _dropouts(elapsed: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Where an intermittent contact is open: alternating dropouts and holds, from a dropout at onset."""
    edges, t, dropped = [], 0.0, True
    while t <= (elapsed[-1] if elapsed.size else 0.0):
        edges.append(t)
        t += rng.uniform(*(INTERMITTENT_ON_S if dropped else INTERMITTENT_OFF_S))
        dropped = not dropped
    return np.searchsorted(edges, elapsed, side="right") % 2 == 1


def apply_overlay(reading: np.ndarray, relative: np.ndarray, pinned: np.ndarray) -> np.ndarray:
    """The faulty reading: pinned where a circuit fault holds it, else the relative deviation applied."""
    return np.where(np.isnan(pinned), reading * (1.0 + relative), pinned)


def hold_reading(
    reading: np.ndarray, held_now: np.ndarray, held_before: np.ndarray, frozen: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One sample of stuck sensors, elementwise over any batch shape: the measured and the frozen values.

    Where a hold starts (held now, not at the sample before) the reading is captured; while held the
    captured value is measured; elsewhere the reading passes and `frozen` is kept as it was. The first
    sample's `held_before` is all False and its `frozen` anything (NaN), so a hold from the start
    captures the first reading.
    """
    frozen = np.where(held_now & ~held_before, reading, frozen)
    return np.where(held_now, frozen, reading), frozen


def hold_series(readings: np.ndarray, held: np.ndarray) -> np.ndarray:
    """`hold_reading` along the first axis at once: each held run reads its first sample throughout."""
    n = len(readings)
    starts = held & ~np.concatenate([np.zeros_like(held[:1]), held[:-1]])
    steps = np.arange(n).reshape((n,) + (1,) * (held.ndim - 1))
    since = np.maximum.accumulate(np.where(starts, steps, 0), axis=0)  # each sample's latest hold start
    return np.where(held, np.take_along_axis(readings, since, axis=0), readings)


def inject(
    sensors: np.ndarray,
    time: np.ndarray,
    events: list[FaultEvent],
    contract: ContractParams,
    spike_rate: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop injection into recorded sensor signals (T, 6); returns the faulty signals and labels.

    A stuck interval holds the recorded reading of its first sample.
    """
    overlay = fault_overlay(events, time, contract, spike_rate)
    faulty = apply_overlay(sensors, overlay.relative, overlay.pinned)
    return hold_series(faulty, overlay.held), overlay.labels
