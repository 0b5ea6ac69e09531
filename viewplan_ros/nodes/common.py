"""Plumbing the four nodes share: parameter declaration, object loading, clean spinning."""
from __future__ import annotations

import json
import sys
import threading
from typing import Any, Callable

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import (
    ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor,
)
from rclpy.node import Node

from ..core.sensor import SensorModel


def declare(node: Node, name: str, default: Any, description: str) -> Any:
    """Declare a parameter with a description (shown by `ros2 param describe`)."""
    return node.declare_parameter(
        name, default, ParameterDescriptor(description=description)
    ).value


def declare_object_parameters(node: Node) -> None:
    declare(node, "mesh", "", "mesh file to inspect (STL/PLY/OBJ); empty: bundled default motor")
    declare(node, "motor_seed", -1, "generate a starter motor with this seed instead (-1: off)")
    declare(node, "target_size", 0.0, "scale the largest extent to this many metres (0: as is)")


def _getter(node: Node, overrides: dict | None) -> Callable[[str], Any]:
    overrides = overrides or {}
    return lambda name: overrides[name] if name in overrides else node.get_parameter(name).value


def object_from_parameters(node: Node, overrides: dict | None = None):
    """(mesh, name) from the mesh/motor_seed/target_size parameters; raises on bad input.

    ``overrides`` holds values about to be set, so a change is checked before it is taken.
    """
    from ..core.objects import load_object  # trimesh: only nodes that load objects pay for it

    get = _getter(node, overrides)
    seed = int(get("motor_seed"))
    return load_object(get("mesh") or None, seed if seed >= 0 else None,
                       float(get("target_size")) or None)


def declare_sensor_parameters(node: Node, near: float = 0.30, far: float = 0.50) -> None:
    defaults = SensorModel(near=near, far=far)
    declare(node, "width", defaults.width, "image width [px]")
    declare(node, "height", defaults.height, "image height [px]")
    declare(node, "fov_x_deg", defaults.fov_x_deg, "horizontal opening angle [deg]")
    declare(node, "fov_y_deg", defaults.fov_y_deg, "vertical opening angle [deg]")
    declare(node, "near", defaults.near, "working range start, along the ray [m]")
    declare(node, "far", defaults.far, "working range end, along the ray [m]")


def sensor_from_parameters(node: Node, overrides: dict | None = None) -> SensorModel:
    get = _getter(node, overrides)
    return SensorModel(int(get("width")), int(get("height")), float(get("fov_x_deg")),
                       float(get("fov_y_deg")), float(get("near")), float(get("far")))


def trigger_json(success: bool, **payload: Any) -> tuple[bool, str]:
    return success, json.dumps(payload, separators=(",", ":"))


def call_service(client, request, timeout: float, what: str):
    """Call a service from inside a callback (other threads spin the reply in); raises
    TimeoutError naming ``what`` and the service when it is missing or does not answer."""
    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"{what}: service {client.srv_name} not available within "
                           f"{timeout} s")
    done = threading.Event()
    future = client.call_async(request)
    future.add_done_callback(lambda _: done.set())
    if not done.wait(timeout) or future.result() is None:
        raise TimeoutError(f"{what}: no answer from {client.srv_name} within {timeout} s")
    return future.result()


class StampWaiter:
    """Lets a service callback wait until a subscription has seen a given header stamp."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._latest: dict[str, tuple[tuple[int, int], Any]] = {}

    def put(self, key: str, stamp: tuple[int, int], value: Any) -> None:
        with self._cond:
            self._latest[key] = (stamp, value)
            self._cond.notify_all()

    def latest(self, key: str) -> tuple[tuple[int, int], Any] | None:
        with self._cond:
            return self._latest.get(key)

    def wait_for(self, key: str, stamp: tuple[int, int], timeout: float) -> Any | None:
        """Value stored under ``key`` once its stamp is ``stamp`` or later, else None."""
        def ready() -> bool:
            item = self._latest.get(key)
            return item is not None and item[0] >= stamp

        with self._cond:
            if not self._cond.wait_for(ready, timeout=timeout):
                return None
            return self._latest[key][1]


def spin_node(factory: Callable[[], Node], threads: int = 1, args: list[str] | None = None) -> int:
    """Run one node until SIGINT/SIGTERM; returns the process exit code (0 on clean stop)."""
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    code = 0
    try:
        node = factory()
        executor = (MultiThreadedExecutor(num_threads=threads) if threads > 1
                    else SingleThreadedExecutor())
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # a node that cannot start says why and exits non-zero
        print(f"fatal: {type(exc).__name__}: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
