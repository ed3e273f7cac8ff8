"""Synthetic sensors: three gimballed platforms, the ACIP strapdown package, ground radars.

Each sensor module exposes ``simulate(settings, truth, frames, seed)`` returning its
estimator-side record(s) (``None`` when disabled) and a dict of the error values it drew,
written under ``/sensor_errors/<sensor>/`` so that scoring can see them (the estimator
never reads them). Error-dict convention: ``{path: value}`` where ``path`` may contain
``/`` (sub-groups) and ``value`` is either ``(array, units)`` or a bare array in SI units
(written with ``units = "SI"``). :func:`sense` composes the three; :meth:`SensorData.to_h5`
/ :meth:`SensorData.from_h5` write and read a sensors file (``/imu/1..N``, ``/acip``,
``/tracking``, ``/sensor_errors``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import h5py
import numpy as np

from estimator.h5store import write_array
from estimator.records import AcipData, PlatformData, Tracking
from sim.schema import StrictModel
from sim.sensors.acip import AcipSettings
from sim.sensors.platform_imu_settings import PlatformImuSettings
from sim.sensors.tracking import TrackingSettings


class SensorSettings(StrictModel):
    """The ``sensors`` section of a scenario."""

    platform_imu: PlatformImuSettings = PlatformImuSettings()
    acip: AcipSettings = AcipSettings()
    tracking: TrackingSettings = TrackingSettings()


@dataclass
class SensorData:
    """Everything the estimator may see, plus the drawn errors (for scoring only)."""

    imu: list[PlatformData]
    acip: AcipData | None
    tracking: Tracking | None
    errors: dict = field(default_factory=dict)
    """``{"platform_imu": {...}, "acip": {...}, "tracking": {...}}`` as the sensors returned
    them; read back from a file, values are plain arrays."""

    def to_h5(self, parent: h5py.Group) -> None:
        """Write ``/imu/N``, ``/acip``, ``/tracking`` (those present) and ``/sensor_errors``."""
        for record in self.imu:
            record.to_h5(parent)
        if self.acip is not None:
            self.acip.to_h5(parent)
        if self.tracking is not None:
            self.tracking.to_h5(parent)
        root = parent.require_group("sensor_errors")
        root.attrs["description"] = "errors drawn by the sensor models (scoring only; not sensor data)"
        for sensor, errors in self.errors.items():
            group = root.require_group(sensor)
            for path, value in (errors or {}).items():
                _write_error(group, path, value)

    @classmethod
    def from_h5(cls, parent: h5py.Group) -> "SensorData":
        """Read what :meth:`to_h5` wrote (missing ``/acip`` or ``/tracking`` → ``None``)."""
        imu = [PlatformData.from_h5(parent, unit) for unit in PlatformData.units_in(parent)]
        acip = AcipData.from_h5(parent) if "acip" in parent else None
        tracking = Tracking.from_h5(parent) if "tracking" in parent else None
        errors = {}
        if "sensor_errors" in parent:
            for sensor, group in parent["sensor_errors"].items():
                flat = {}
                group.visititems(lambda name, obj, flat=flat: flat.__setitem__(name, _read_error(obj))
                                 if isinstance(obj, h5py.Dataset) else None)
                errors[sensor] = flat
        return cls(imu=imu, acip=acip, tracking=tracking, errors=errors)


def _write_error(group: h5py.Group, path: str, value) -> None:
    if isinstance(value, tuple) and len(value) == 2 and isinstance(value[1], str):
        arr, units = np.asarray(value[0]), value[1]
    else:
        arr = np.asarray(value)
        units = "1" if arr.dtype.kind in "biuUSO" else "SI"
    head, _, name = path.rpartition("/")
    write_array(group.require_group(head) if head else group, name, arr, units)


def _read_error(ds: h5py.Dataset):
    value = ds[()]
    if ds.dtype.kind == "O" or isinstance(value, bytes):
        value = np.asarray(ds.asstr()[()])
    return value


def seeds(scenario_seed: int) -> dict[str, np.random.SeedSequence]:
    """Independent random streams per sensor, all derived from the scenario seed."""
    imu, acip, tracking = np.random.SeedSequence(scenario_seed).spawn(3)
    return {"platform_imu": imu, "acip": acip, "tracking": tracking}


def sense(scenario, truth) -> SensorData:
    """All sensors of ``scenario`` observing ``truth``, each from its own seed stream."""
    from estimator.frames import EarthFrames
    from sim.sensors import acip, platform_imu, tracking

    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    streams = seeds(scenario.seed)
    cfg = scenario.sensors
    imu, imu_errors = platform_imu.simulate(cfg.platform_imu, truth, frames, streams["platform_imu"])
    acip_data, acip_errors = acip.simulate(cfg.acip, truth, frames, streams["acip"])
    track, track_errors = tracking.simulate(cfg.tracking, truth, frames, streams["tracking"])
    return SensorData(imu=imu, acip=acip_data, tracking=track,
                      errors={"platform_imu": imu_errors, "acip": acip_errors,
                              "tracking": track_errors})
