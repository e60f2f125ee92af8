"""Event-level scores of a blind campaign, as an operator meets the diagnoser (issue 14). Pure: no I/O.

An event is detected when an interval on its sensor overlaps [onset, end + grace_s): windows lag, so an
interval opened just after a fault ends is still that fault's. The first overlapping interval the diagnoser
knew of (`detected_at`; one without it at its `end_time`) is what the operator is told: its kind decides
isolation and the confusion, its `detected_at` the delay (counted from the onset at the earliest), and
the kind its alarm was raised as, live (`raised_as`, where the intervals carry it), isolation at the raise
(the type a live operator was told first; the kind is the event's whole course). An
interval that overlaps none of its sensor's events is a false alarm; a sensor's healthy time is the rest
of its recordings. Headline, per-sensor and per-type figures count events of amplitude ≥
`headline_min_amplitude` and every event of a kind without one (circuits, stuck); the bands show all.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import pandas as pd
from scipy.stats import chi2

from aerofdi.channels import FAULT_TYPES, NORMAL, SENSORS, UNKNOWN, fault_column
from aerofdi.classifier.metrics import calibration_gap, confidence_bins

MISSED = "missed"  # the reported category of an event no interval overlaps
UNSIZED = ("short_circuit", "open_circuit", "stuck")  # kinds without an amplitude: always in the headline
GRACE_S = 2.0  # seconds after an event's end that an interval still counts as its detection
HEADLINE_MIN_AMPLITUDE = 0.02
BANDS = (0.0, 0.005, 0.01, 0.02, 0.05, np.inf)  # relative amplitude band edges, each [lo, hi)
RESAMPLES = 1000
TRUTH_COLUMNS = ["recording", "sensor", "kind", "amplitude", "onset_s", "end_s"]
REPORT_COLUMNS = ["recording", "sensor", "kind", "start_time", "end_time", "confidence", "detected_at"]
KEYS = ["recording", "sensor"]
# Per recording, the sums every headline is a ratio of (`_recording_sums`), in this order.
COUNTED = [
    "events",
    "detected",
    "isolated",
    "isolated_at_raise",
    "unknown",
    "unknown_reported",
    "unknown_wrong",
]
SUMS = [*COUNTED, "alarms", "hours"]
RAISED_AS = "raised_as"  # an interval's kind as its alarm was raised, live (optional: else its kind)


@dataclass(frozen=True)
class Scores:
    """A campaign's scores: the report's nested dict, one row per event, and the false alarms."""

    summary: dict  # issue 14's JSON shape; floats, None where a figure cannot be had
    events: pd.DataFrame  # the truth plus expected, reported, detected, isolated, delays, headline, band
    alarms: pd.DataFrame  # the intervals that overlap none of their sensor's events (`false_alarm_table`)
    resampled: Resampled  # the headline figures of each bootstrap resample, for paired comparisons


def fault_events(frame: pd.DataFrame, sensor: str) -> list[tuple[str, int, int]]:
    """(type, first row, end row) of each labelled fault run of `sensor` in one recording."""
    labels = frame[fault_column(sensor)].to_numpy(str)
    change = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts, ends = np.r_[0, change], np.r_[change, len(labels)]
    return [(labels[a], int(a), int(b)) for a, b in zip(starts, ends, strict=True) if labels[a] != NORMAL]


def labelled_truth(recordings: Mapping[str, pd.DataFrame]) -> tuple[pd.DataFrame, pd.Series]:
    """The truth table of labelled recordings (amplitudes unknown: NaN) and each one's duration in seconds.

    Each recording's `time` must run from 0, as the campaign's do (the healthy time starts there).
    """
    rows, durations = [], {}
    for name, frame in recordings.items():
        time = frame["time"].to_numpy(float)
        step = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
        durations[name] = time[-1] + step
        for sensor in SENSORS:
            for kind, a, b in fault_events(frame, sensor):
                rows.append([name, sensor, kind, np.nan, time[a], time[b - 1] + step])
    return pd.DataFrame(rows, columns=TRUTH_COLUMNS), pd.Series(durations, dtype=float)


def _checked(frame: pd.DataFrame, columns: Sequence[str], what: str) -> pd.DataFrame:
    """`frame` indexed 0..n-1, refused if a column is missing or a sensor is not the rig's."""
    missing = [c for c in columns if c not in frame]
    if missing:
        raise ValueError(f"{what}: missing columns {missing}")
    strange = set(frame["sensor"]) - set(SENSORS)
    if strange:
        raise ValueError(f"{what}: unknown sensors {sorted(strange)}")
    return frame.reset_index(drop=True)


def _truth(truth: pd.DataFrame) -> pd.DataFrame:
    """The truth checked, its times and amplitudes as floats (an empty one too), NaN where no drift is seen."""
    truth = _checked(truth, TRUTH_COLUMNS, "truth")
    truth = truth if "drift_visible_s" in truth else truth.assign(drift_visible_s=np.nan)
    return truth.astype(dict.fromkeys(["amplitude", "onset_s", "end_s", "drift_visible_s"], float))


def overlaps(truth: pd.DataFrame, intervals: pd.DataFrame, grace_s: float) -> pd.DataFrame:
    """Every (event, interval) pair of one recording and sensor that overlaps [onset, end + grace_s):
    the truth's columns with `event` (its row) and the interval's with `interval` (its row).

    `end_time` is an interval's last sample, so it overlaps an onset it ends on.
    """
    reports = _checked(intervals, REPORT_COLUMNS, "intervals")
    events = truth[[*KEYS, "onset_s", "end_s"]].assign(event=np.arange(len(truth)))
    reports = reports[REPORT_COLUMNS].assign(
        interval=np.arange(len(reports)),
        known_at=reports["detected_at"].fillna(reports["end_time"]),
        raised_as=reports[RAISED_AS] if RAISED_AS in reports else reports["kind"],
    )
    pairs = events.merge(reports, on=KEYS)
    return pairs[_overlapping(pairs, grace_s)]


def _overlapping(pairs: pd.DataFrame, grace_s: float) -> pd.Series:
    """Where each pair's reported interval overlaps its event's [onset, end + grace_s)."""
    return (pairs["start_time"] < pairs["end_s"] + grace_s) & (pairs["end_time"] >= pairs["onset_s"])


def match_events(truth: pd.DataFrame, intervals: pd.DataFrame, grace_s: float = GRACE_S) -> pd.DataFrame:
    """One row per event: what the operator was told first about it, and when; the report's figures use it.

    Adds `expected` (the kind, or `unknown` for a kind outside FAULT_TYPES), `reported` (the first
    interval's kind, or `missed`), `detected`, `isolated` (reported == expected), `raised_as` (the first
    interval's kind at its raise, or `missed`), `isolated_at_raise`, `confidence`, `delay_s` (from the
    onset) and `delay_visible_s` (from `drift_visible_s`, NaN where there is none).
    """
    truth = _truth(truth)
    first = (
        overlaps(truth, intervals, grace_s)
        .sort_values(["known_at", "start_time"], kind="stable")
        .drop_duplicates("event")
        .set_index("event")
        .reindex(np.arange(len(truth)))
    )
    expected = truth["kind"].where(truth["kind"].isin(FAULT_TYPES), UNKNOWN)
    reported = first["kind"].fillna(MISSED).to_numpy(object)
    raised_as = first[RAISED_AS].fillna(MISSED).to_numpy(object)
    told = np.maximum(first["known_at"].to_numpy(float), truth["onset_s"].to_numpy(float))
    return truth.assign(
        expected=expected,
        reported=reported,
        detected=first["kind"].notna().to_numpy(),
        isolated=reported == expected.to_numpy(object),
        raised_as=raised_as,
        isolated_at_raise=raised_as == expected.to_numpy(object),
        confidence=first["confidence"].to_numpy(float),
        delay_s=told - truth["onset_s"].to_numpy(float),
        delay_visible_s=told - truth["drift_visible_s"].to_numpy(float),
    )


def false_alarms(truth: pd.DataFrame, intervals: pd.DataFrame, grace_s: float = GRACE_S) -> pd.DataFrame:
    """The reported intervals that overlap none of their sensor's events in their recording.

    Healthy and faulty recordings alike: an interval on N2 while N1 is faulty is a false alarm on N2.
    """
    matched = overlaps(_truth(truth), intervals, grace_s)["interval"].unique()
    return intervals.reset_index(drop=True).drop(index=matched)


def false_alarm_table(truth: pd.DataFrame, alarms: pd.DataFrame, grace_s: float = GRACE_S) -> pd.DataFrame:
    """The false alarms as an engineer reads them: recording, sensor, what was said and when, and
    `fault_elsewhere`, the faults on other sensors of that recording overlapping it ("" in healthy
    running). A false alarm during another sensor's fault is the spill-over that isolation must stop."""
    truth = _truth(truth)
    columns = ["recording", "sensor", "kind", "start_time", "end_time", "confidence"]
    table = alarms.reset_index(drop=True)[columns]
    pairs = table.assign(alarm=np.arange(len(table))).merge(
        truth[["recording", "sensor", "kind", "onset_s", "end_s"]], on="recording", suffixes=("", "_fault")
    )
    near = (pairs["sensor_fault"] != pairs["sensor"]) & _overlapping(pairs, grace_s)
    named = pairs[near].assign(fault=lambda p: p["sensor_fault"] + " " + p["kind_fault"])
    elsewhere = named.groupby("alarm")["fault"].agg(lambda f: ", ".join(sorted(set(f))))
    return table.assign(fault_elsewhere=elsewhere.reindex(np.arange(len(table)), fill_value="").to_numpy())


def alarm_right(truth: pd.DataFrame, intervals: pd.DataFrame, grace_s: float = GRACE_S) -> np.ndarray:
    """Per reported interval (in order), whether what it says is so: a fault of the type it names
    overlaps it on its sensor, or, for `unknown`, any fault does (unknown claims only a fault of no
    trained type). What a reported confidence is the probability of."""
    truth = _truth(truth)
    pairs = overlaps(truth, intervals, grace_s)
    expected = truth["kind"].where(truth["kind"].isin(FAULT_TYPES), UNKNOWN).to_numpy(object)
    said = pairs["kind"].to_numpy(object)
    right = (said == UNKNOWN) | (said == expected[pairs["event"].to_numpy(int)])
    found = np.zeros(len(intervals), bool)
    found[pairs["interval"].to_numpy(int)[right]] = True
    return found


CONFIDENCE_BINS = 10


def calibration_error(
    confidence: Sequence[float], right: Sequence[bool], bins: int = CONFIDENCE_BINS
) -> dict:
    """Expected calibration error of the alarms' stated confidence against whether they were right, and
    the reliability table (its non-empty bins: `lo`, `hi`, `alarms`, `confidence`, `accuracy`).

    ECE = sum over equal-width confidence bins of (share of alarms in the bin) x |accuracy - mean
    confidence| (Naeini et al. 2015, as the window classifiers' is); 0 for a calibrated diagnoser.
    """
    right = np.asarray(right, bool)
    table = confidence_bins(np.asarray(confidence, float), right, bins)
    return {
        "ece": _num(calibration_gap(table)) if len(table) else None,
        "alarms": int(right.size),
        "right": int(right.sum()),
        "bins": [
            {
                "lo": row.bin / bins,
                "hi": (row.bin + 1) / bins,
                "alarms": int(row.count),
                "confidence": float(row.confidence),
                "accuracy": float(row.accuracy),
            }
            for row in table.itertuples(index=False)
        ],
    }


def healthy_hours(
    truth: pd.DataFrame, durations_s: Mapping[str, float] | pd.Series, grace_s: float = GRACE_S
) -> pd.DataFrame:
    """Hours per (recording, sensor) outside that sensor's events and their grace: where alarms are false.

    `durations_s` gives each recording's length in seconds, its time running from 0; every recording of
    the campaign, healthy ones included, must be there.
    """
    truth, durations = _truth(truth), pd.Series(durations_s, dtype=float)
    absent = set(truth["recording"]) - set(durations.index)
    if absent:
        raise ValueError(f"truth: recordings without a duration {sorted(absent)}")
    spans = truth[KEYS].assign(
        lo=truth["onset_s"].clip(lower=0.0).to_numpy(float),
        hi=np.minimum(truth["end_s"] + grace_s, durations[truth["recording"]].to_numpy()),
    )
    spans = spans.sort_values([*KEYS, "lo"])
    # Sorted by start, what earlier spans cover of [lo, hi) is [lo, the furthest end so far).
    reach = spans.assign(reach=spans.groupby(KEYS)["hi"].cummax()).groupby(KEYS)["reach"].shift()
    covered = (spans["hi"] - np.maximum(spans["lo"], reach.fillna(-np.inf))).clip(lower=0.0)
    covered = covered.groupby([spans["recording"], spans["sensor"]]).sum()
    grid = pd.MultiIndex.from_product([durations.index, SENSORS], names=KEYS)
    seconds = durations.reindex(grid.get_level_values(0)).to_numpy() - covered.reindex(grid, fill_value=0.0)
    return seconds.div(3600.0).rename("hours").reset_index()


def poisson_rate(count: int, hours: float) -> dict[str, float | list[float]]:
    """`count` alarms in `hours`: the rate, its exact one-sided 95 % upper bound and two-sided 95 % interval.

    Garwood's chi-square bounds: upper = chi2.ppf(0.95, 2(k+1)) / 2 / T, so no alarm in T hours gives
    -ln(0.05) / T ≈ 3.0 / T, which is what a claim of a low rate needs healthy hours for.
    """
    if hours <= 0:
        return {"value": np.nan, "upper95": np.nan, "poisson_ci95": [np.nan, np.nan]}
    lower = chi2.ppf(0.025, 2 * count) / 2 / hours if count else 0.0
    return {
        "value": count / hours,
        "upper95": chi2.ppf(0.95, 2 * (count + 1)) / 2 / hours,
        "poisson_ci95": [lower, chi2.ppf(0.975, 2 * (count + 1)) / 2 / hours],
    }


def _kappa(counts: np.ndarray) -> np.ndarray:
    """Cohen's kappa of confusion counts (..., C, C); NaN where chance agreement is total."""
    n = counts.sum(axis=(-2, -1))
    with np.errstate(invalid="ignore", divide="ignore"):
        observed = np.trace(counts, axis1=-2, axis2=-1) / n
        chance = (counts.sum(axis=-1) * counts.sum(axis=-2)).sum(axis=-1) / n**2
        return (observed - chance) / (1 - chance)


def _confusion(
    true: np.ndarray, reported: np.ndarray, labels: np.ndarray, groups: np.ndarray, size: int
) -> np.ndarray:
    """Confusion counts (size, C, C) of each group (a recording's index)."""
    counts = np.zeros((size, len(labels), len(labels)))
    np.add.at(counts, (groups, np.searchsorted(labels, true), np.searchsorted(labels, reported)), 1)
    return counts


def cohen_kappa(true: Sequence[str], reported: Sequence[str]) -> float:
    """Agreement of the true and reported kinds beyond what their shares give by chance (ProDiMES' score).

    `missed` is a reported category like any other; NaN where chance agreement is total.
    """
    true, reported = np.asarray(true, dtype=object), np.asarray(reported, dtype=object)
    labels = np.unique(np.concatenate([true, reported]))
    return float(_kappa(_confusion(true, reported, labels, np.zeros(len(true), int), 1))[0])


def pava(y: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Pool-adjacent-violators: the weighted least-squares non-decreasing fit of `y`."""
    level, total, size = [], [], []
    for value, w in zip(y, weight):
        level.append(value), total.append(w), size.append(1)
        while len(level) > 1 and level[-2] > level[-1]:
            w = total[-2] + total[-1]
            level[-2] = (level[-2] * total[-2] + level[-1] * total[-1]) / w
            total[-2], size[-2] = w, size[-2] + size[-1]
            level.pop(), total.pop(), size.pop()
    return np.repeat(level, size)


def detectable_amplitude(
    amplitude: Sequence[float], detected: Sequence[bool], min_events: int = 4
) -> dict[str, float | None]:
    """Amplitudes at which 50 % and 90 % of events are detected, from the isotonic fit of detection on it.

    Isotonic (monotone, no shape assumed) rather than logistic: detection often goes from none to all
    between two tried amplitudes, where a logistic fit has no finite slope. A crossing is interpolated
    linearly in log amplitude between neighbouring tried amplitudes. None where fewer than `min_events`
    events have an amplitude, where the fit starts at the level (all detected: the threshold lies below
    what was tried), or never reaches it.
    """
    frame = pd.DataFrame({"a": np.asarray(amplitude, float), "d": np.asarray(detected, float)})
    frame = frame[frame["a"] > 0]
    if len(frame) < min_events:
        return {"p50": None, "p90": None}
    tried = frame.groupby("a")["d"].agg(["mean", "size"])
    x, fit = np.log(tried.index.to_numpy()), pava(tried["mean"].to_numpy(), tried["size"].to_numpy())
    found: dict[str, float | None] = {}
    for name, level in (("p50", 0.5), ("p90", 0.9)):
        i = int(np.argmax(fit >= level)) if (fit >= level).any() else -1
        if i <= 0:
            found[name] = None
            continue
        step = (level - fit[i - 1]) / (fit[i] - fit[i - 1])
        found[name] = float(np.exp(x[i - 1] + step * (x[i] - x[i - 1])))
    return found


def _num(value) -> float | None:
    return None if value is None or not np.isfinite(value) else float(value)


def _delays(values: pd.Series) -> dict[str, float | None]:
    finite = values.to_numpy(float)
    finite = finite[np.isfinite(finite)]
    if not finite.size:
        return {"median": None, "p90": None}
    return {"median": float(np.median(finite)), "p90": float(np.percentile(finite, 90))}


def rates(events: pd.DataFrame) -> dict:
    """Detection rate, isolation accuracy (isolated over all events, missed ones included) and delays."""
    n = len(events)
    return {
        "events": n,
        "detection_rate": _num(events["detected"].mean()) if n else None,
        "isolation_accuracy": _num(events["isolated"].mean()) if n else None,
        "isolation_at_raise": _num(events["isolated_at_raise"].mean()) if n else None,
        "delay_s": _delays(events["delay_s"]),
        "delay_visible_s": _delays(events["delay_visible_s"]),
    }


def _recording_sums(
    events: pd.DataFrame, alarms: pd.DataFrame, hours: pd.DataFrame
) -> tuple[np.ndarray, np.ndarray]:
    """Per recording (hours' order), the SUMS of the headline events and its confusion (R, C, C)."""
    recordings = pd.Index(hours["recording"].unique())
    outside = events["expected"] == UNKNOWN
    counts = (
        pd.DataFrame(
            {
                "recording": events["recording"],
                "events": 1,
                "detected": events["detected"],
                "isolated": events["isolated"],
                "isolated_at_raise": events["isolated_at_raise"],
                "unknown": outside,
                "unknown_reported": outside & events["isolated"],
                "unknown_wrong": outside & events["reported"].isin(FAULT_TYPES),
            }
        )
        .groupby("recording")[COUNTED]
        .sum()
    )
    per = pd.concat(
        [
            counts,
            alarms.groupby("recording").size().rename("alarms"),
            hours.groupby("recording")["hours"].sum(),
        ],
        axis=1,
    )
    sums = per.reindex(recordings, fill_value=0)[SUMS].fillna(0).to_numpy(float)
    true, told = events["expected"].to_numpy(object), events["reported"].to_numpy(object)
    labels = np.unique(np.concatenate([true, told, [MISSED]]))
    return sums, _confusion(true, told, labels, recordings.get_indexer(events["recording"]), len(recordings))


def _headlines(sums: np.ndarray, confusion: np.ndarray) -> dict[str, np.ndarray]:
    """The headlines from summed counts (..., SUMS) and confusions: one formula for the point and resamples."""
    s = dict(zip(SUMS, np.moveaxis(sums, -1, 0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "detection_rate": s["detected"] / s["events"],
            "isolation_accuracy": s["isolated"] / s["events"],
            "isolation_at_raise": s["isolated_at_raise"] / s["events"],
            "kappa": _kappa(confusion),
            "false_alarms_per_sensor_hour": s["alarms"] / s["hours"],
            "unknown_reported": s["unknown_reported"] / s["unknown"],
            "unknown_wrong_type": s["unknown_wrong"] / s["unknown"],
        }


@dataclass(frozen=True)
class Resampled:
    """The headline figures at the point and in each bootstrap resample, with the recordings drawn from:
    two diagnosers scored on one campaign with one seed draw the same recordings in every resample."""

    recordings: tuple[str, ...]
    point: dict[str, float]
    spread: dict[str, np.ndarray]  # per figure, one value per resample


def resampled(
    events: pd.DataFrame, alarms: pd.DataFrame, hours: pd.DataFrame, resamples: int = RESAMPLES, seed: int = 0
) -> Resampled:
    """The headline figures over `events`, and over each of `resamples` bootstrap resamples (seeded).

    A resample draws whole recordings with replacement (one run's events share its operating history, so
    they are not independent), and sums their counts and healthy hours, healthy recordings included.
    """
    sums, confusion = _recording_sums(events, alarms, hours)
    point = _headlines(sums.sum(axis=0), confusion.sum(axis=0))
    draws = np.random.default_rng(seed).multinomial(len(sums), np.full(len(sums), 1 / len(sums)), resamples)
    spread = _headlines(draws @ sums, np.tensordot(draws, confusion, axes=(1, 0)))
    recordings = tuple(str(r) for r in hours["recording"].unique())
    return Resampled(recordings, {k: float(v) for k, v in point.items()}, spread)


def _interval(values: np.ndarray) -> list[float | None]:
    finite = values[np.isfinite(values)]
    ci = np.percentile(finite, [2.5, 97.5]) if finite.size else [np.nan, np.nan]
    return [_num(ci[0]), _num(ci[1])]


def paired_difference(ours: Resampled, theirs: Resampled) -> dict[str, dict]:
    """Per headline figure, ours less theirs, with the 95 % interval of that difference over the same
    resamples: the events and healthy hours are shared, so the interval is far narrower than the two
    figures' own intervals suggest, and a difference is claimed where it excludes 0."""
    if ours.recordings != theirs.recordings or any(
        ours.spread[k].shape != theirs.spread[k].shape for k in ours.spread
    ):
        raise ValueError("paired difference: the two were not scored on the same recordings and resamples")
    return {
        name: {
            "value": _num(ours.point[name] - theirs.point[name]),
            "ci95": _interval(ours.spread[name] - theirs.spread[name]),
        }
        for name in ours.point
    }


def headline(figures: Resampled, alarms: pd.DataFrame, hours: pd.DataFrame) -> dict:
    """The headline figures with percentile bootstrap 95 % intervals, and the false alarms' Poisson bounds."""
    found = {
        name: {"value": _num(value), "ci95": _interval(figures.spread[name])}
        for name, value in figures.point.items()
    }
    poisson = poisson_rate(len(alarms), float(hours["hours"].sum()))
    found["false_alarms_per_sensor_hour"] |= {
        "upper95": _num(poisson["upper95"]),
        "poisson_ci95": [_num(v) for v in poisson["poisson_ci95"]],
        "count": len(alarms),
    }
    return found


def _rate(count: int, hours: float) -> dict:
    poisson = poisson_rate(count, hours)
    return {
        "value": _num(poisson["value"]),
        "upper95": _num(poisson["upper95"]),
        "count": count,
        "healthy_hours": hours,
    }


def _per_sensor(events: pd.DataFrame, alarms: pd.DataFrame, hours: pd.DataFrame, quiet: pd.DataFrame) -> dict:
    """Per sensor, its events' rates and its false alarms over its own healthy hours; and apart, those
    in healthy running (`quiet`: no sensor faulty) and those during another sensor's fault, each over
    its own hours (issue 16 bounds both)."""
    found = {}
    for sensor in SENSORS:
        row = rates(events[events["sensor"] == sensor])
        mine = alarms[alarms["sensor"] == sensor]
        exposure = float(hours.loc[hours["sensor"] == sensor, "hours"].sum())
        running = float(quiet.loc[quiet["sensor"] == sensor, "hours"].sum())
        elsewhere = int((mine["fault_elsewhere"] != "").sum())
        row["false_alarms_per_hour"] = _rate(len(mine), exposure)
        row["false_alarms_per_hour_healthy_running"] = _rate(len(mine) - elsewhere, running)
        beside = exposure - running if exposure - running > 1e-9 else 0.0  # no round-off hours
        row["false_alarms_per_hour_faults_elsewhere"] = _rate(elsewhere, beside)
        found[sensor] = {k: v for k, v in row.items() if not k.startswith("delay")}
    return found


def score(
    truth: pd.DataFrame,
    intervals: pd.DataFrame,
    durations_s: Mapping[str, float] | pd.Series,
    *,
    grace_s: float = GRACE_S,
    headline_min_amplitude: float = HEADLINE_MIN_AMPLITUDE,
    bands: Sequence[float] = BANDS,
    resamples: int = RESAMPLES,
    seed: int = 0,
) -> Scores:
    """A campaign's scores from its truth, the diagnoser's intervals and every recording's duration."""
    absent = set(intervals["recording"]) - set(pd.Series(durations_s).index)
    if absent:
        raise ValueError(f"intervals: recordings without a duration {sorted(absent)}")
    events = match_events(truth, intervals, grace_s)
    sized = ~events["kind"].isin(UNSIZED)
    labels = [f"[{lo:g}, {hi:g})" for lo, hi in pairwise(bands)]
    band = pd.cut(events["amplitude"], list(bands), right=False, labels=labels).astype(object)
    events = events.assign(
        headline=~sized | (events["amplitude"] >= headline_min_amplitude), band=band.where(sized, None)
    )
    alarms = false_alarm_table(truth, false_alarms(truth, intervals, grace_s), grace_s)
    hours = healthy_hours(truth, durations_s, grace_s)
    # every event on every sensor: what is left is where no sensor was faulty
    quiet = healthy_hours(pd.concat([truth.assign(sensor=s) for s in SENSORS]), durations_s, grace_s)
    top = events[events["headline"]]
    figures = resampled(top, alarms, hours, resamples, seed)
    right = alarm_right(truth, intervals, grace_s)
    summary = {
        "healthy_sensor_hours": float(hours["hours"].sum()),
        "events": len(events),
        "headline_events": len(top),
        "headline_min_amplitude": headline_min_amplitude,
        "grace_s": grace_s,
        "bootstrap": {"resamples": resamples, "seed": seed, "recordings": int(hours["recording"].nunique())},
        "headline": headline(figures, alarms, hours),
        "confidence": calibration_error(intervals["confidence"].to_numpy(float), right),
        "per_sensor": _per_sensor(top, alarms, hours, quiet),
        "per_type": {kind: rates(group) for kind, group in top.groupby("kind")},
        "per_sensor_type": {
            sensor: {kind: rates(g) for kind, g in group.groupby("kind")}
            for sensor, group in top.groupby("sensor")
        },
        "per_band": {label: rates(events[events["band"] == label]) for label in labels},
        "detectable_amplitude": {
            sensor: {
                kind: detectable_amplitude(g["amplitude"], g["detected"]) for kind, g in group.groupby("kind")
            }
            for sensor, group in events.groupby("sensor")
        },
    }
    return Scores(summary=summary, events=events, alarms=alarms, resampled=figures)
