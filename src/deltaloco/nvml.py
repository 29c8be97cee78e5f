"""The GPU's own account of an iteration, from NVML (the driver's management library) through ctypes.

:class:`GpuTelemetry` reads, for one CUDA device: the SM clock [MHz], the active clock-throttle reasons
(NVML's bit mask: power cap, thermal or hardware slowdown, ...), the temperature [deg C], the power draw [W]
and how many processes hold a compute context on it (more than one: the GPU is shared). Each read is a
few driver calls on the host, no device sync. Where there is no NVML (a CPU machine, a driver without the
library) :meth:`GpuTelemetry.open` returns None and nothing is logged. No Python package is needed:
``libnvidia-ml.so.1`` ships with the NVIDIA driver.
"""

from __future__ import annotations

import ctypes
from typing import Any

import torch

NVML_SUCCESS = 0
NVML_ERROR_INSUFFICIENT_SIZE = 7
NVML_CLOCK_SM = 1
NVML_TEMPERATURE_GPU = 0


class GpuTelemetry:
    """NVML readings of one device; build with :meth:`open`."""

    def __init__(self, lib: Any, handle: ctypes.c_void_p) -> None:
        self._lib = lib
        self._handle = handle

    @classmethod
    def open(cls, device: torch.device | str) -> GpuTelemetry | None:
        """The telemetry of CUDA ``device`` (matched by UUID, so ``CUDA_VISIBLE_DEVICES`` does not
        matter), or None without CUDA, without NVML, or when NVML does not know the device."""
        device = torch.device(device)
        if device.type != "cuda" or not torch.cuda.is_available():
            return None
        try:
            lib = ctypes.CDLL("libnvidia-ml.so.1")
        except OSError:
            return None
        try:
            if lib.nvmlInit_v2() != NVML_SUCCESS:
                return None
            index = device.index if device.index is not None else torch.cuda.current_device()
            uuid = str(torch.cuda.get_device_properties(index).uuid)
            handle = ctypes.c_void_p()
            name = uuid if uuid.startswith(("GPU-", "MIG-")) else f"GPU-{uuid}"
            if lib.nvmlDeviceGetHandleByUUID(name.encode(), ctypes.byref(handle)) != NVML_SUCCESS:
                return None
        except (AttributeError, RuntimeError):  # an NVML without these entry points, a torch without uuid
            return None
        return cls(lib, handle)

    def _call(self, names: tuple[str, ...], *args: Any, ok: tuple[int, ...] = (NVML_SUCCESS,)) -> bool:
        """Call the first of ``names`` this NVML exports on the device; whether it answered one of ``ok``."""
        for name in names:
            fn = getattr(self._lib, name, None)
            if fn is not None:
                return fn(self._handle, *args) in ok
        return False

    def read(self) -> dict[str, float]:
        """``GPU/sm_clock_mhz``, ``GPU/throttle_reasons`` (NVML's mask), ``GPU/temperature_c``,
        ``GPU/power_w``, ``GPU/processes``; a reading NVML refuses is left out."""
        out: dict[str, float] = {}
        clock, temp, power = ctypes.c_uint(), ctypes.c_uint(), ctypes.c_uint()
        reasons, count = ctypes.c_ulonglong(), ctypes.c_uint(0)
        if self._call(("nvmlDeviceGetClockInfo",), NVML_CLOCK_SM, ctypes.byref(clock)):
            out["GPU/sm_clock_mhz"] = float(clock.value)
        names = ("nvmlDeviceGetCurrentClocksEventReasons", "nvmlDeviceGetCurrentClocksThrottleReasons")
        if self._call(names, ctypes.byref(reasons)):
            out["GPU/throttle_reasons"] = float(reasons.value)
        if self._call(("nvmlDeviceGetTemperature",), NVML_TEMPERATURE_GPU, ctypes.byref(temp)):
            out["GPU/temperature_c"] = float(temp.value)
        if self._call(("nvmlDeviceGetPowerUsage",), ctypes.byref(power)):
            out["GPU/power_w"] = power.value / 1000.0
        # with no room for the list, NVML answers INSUFFICIENT_SIZE and the count (or SUCCESS and 0)
        names = ("nvmlDeviceGetComputeRunningProcesses_v3", "nvmlDeviceGetComputeRunningProcesses")
        if self._call(names, ctypes.byref(count), None, ok=(NVML_SUCCESS, NVML_ERROR_INSUFFICIENT_SIZE)):
            out["GPU/processes"] = float(count.value)
        return out
