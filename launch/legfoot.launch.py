"""``ros2 launch legfoot_ros legfoot.launch.py input:=TRIAL subject:=subject.yaml markers:=MAP``:
the graph of ``legfoot replay`` (marker source, filter, dynamics, recorder) for users with a full
ROS 2 install. The nodes and their parameters come from ``legfoot_ros.run.graph.replay_nodes``, the
same definitions the package's own launcher uses, so both start the same graph.

Arguments: ``input`` (a recording, C3D, TSV or TRC), ``subject`` (``legfoot calibrate``'s
subject.yaml), ``markers`` (a shipped marker map or a YAML file), ``plates`` (force plates read,
default 2), ``out`` (outputs, default ``legfoot_out``), ``rate`` (playback rate factor, 1.0),
``filter_mode`` (fixed_lag or causal), ``lag_ms`` (the graph's default lag in ms; ``lag_frames``
instead, when given), ``late_ms`` (the late bound), ``filter_in`` (dynamics, default, or node),
``recorder`` (true/false), ``rrd`` (true/false), ``namespace`` (default ``/legfoot``). Unlike ``legfoot replay`` this file does not
calibrate from a static trial, count the plates of the input or write the run's summary.
"""

from __future__ import annotations

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from legfoot_ros.run.graph import replay_nodes

ARGUMENTS = {
    "input": ("", "the trial or recording to replay"),
    "subject": ("", "subject.yaml from legfoot calibrate"),
    "markers": ("", "marker map: a shipped name or a YAML file"),
    "plates": ("2", "force plates read (1..N)"),
    "out": ("legfoot_out", "output directory"),
    "rate": ("1.0", "playback rate factor"),
    "filter_mode": ("fixed_lag", "fixed_lag or causal"),
    "lag_ms": ("", "fixed_lag lag, ms ('': the graph's default)"),
    "lag_frames": ("", "fixed_lag lag, frames, instead of lag_ms ('': lag_ms)"),
    "late_ms": ("", "a frame published more than this past its stated delay counts as late, ms ('': default)"),
    "filter_in": ("dynamics", "dynamics (the dynamics node filters) or node (the filter node runs too)"),
    "recorder": ("true", "record DIR/recording/"),
    "rrd": ("true", "write DIR/legfoot.rrd"),
    "namespace": ("/legfoot", "ROS namespace of the nodes and topics"),
    "overwrite": ("false", "replace an existing out/recording (without it the recorder refuses to start)"),
}
"""Launch argument: (default, description)."""


def _true(text: str) -> bool:
    return text.strip().lower() in ("1", "true", "yes", "on")


def nodes_from_arguments(values: dict[str, str]) -> list:
    """The launch_ros ``Node`` actions for the argument values ``values`` (strings)."""
    nodes = replay_nodes(input_path=values["input"], markers=values["markers"], subject=values["subject"],
                         plates=int(values["plates"]), out=values["out"], filter_mode=values["filter_mode"],
                         lag_frames=int(values["lag_frames"]) if values["lag_frames"] else None,
                         lag_ms=float(values["lag_ms"]) if values["lag_ms"] else None,
                         **({"late_ms": float(values["late_ms"])} if values["late_ms"] else {}),
                         rate=float(values["rate"]),
                         filter_in=values["filter_in"], recorder=_true(values["recorder"]), rrd=_true(values["rrd"]),
                         namespace=values["namespace"], overwrite=_true(values["overwrite"]))
    return [Node(package="legfoot_ros", executable=n.executable, name=n.node_name, namespace=n.namespace,
                 parameters=[n.parameters], output="screen",
                 # a respawned recorder needs a segment of its own (legfoot's runner gives it one)
                 respawn=n.respawn and n.module != "recorder") for n in nodes]


def _nodes(context, *_args, **_kwargs) -> list:
    return nodes_from_arguments({name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS})


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([*(DeclareLaunchArgument(name, default_value=default, description=text)
                                for name, (default, text) in ARGUMENTS.items()),
                              OpaqueFunction(function=_nodes)])
