#!/usr/bin/env python3
"""Writes config/foxglove/<robot>.json, the Foxglove layouts of `spine foxglove`
(docs/foxglove.md): the 3D view (URDF and frame transforms), desired against actual
joint positions, efforts, and the driver's status. Run from the repository root after
changing a robot's joints or the bridge's topics; tests/it/foxglove.rs checks that every
topic and field a layout names exists.
"""

import json
import pathlib

# robot: (channel prefix, joint names in the order of every vector)
ROBOTS = {
    "balancer": ("BALANCER", ["x", "theta1", "theta2", "psi"]),
    "arm2": ("ARM2", ["q1", "q2"]),
    "arm3": ("ARM3", ["q1", "q2", "q3"]),
    "ur5e": (
        "UR5E",
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ],
    ),
}

COLORS = ["#4e98e2", "#f5774d", "#61cbff", "#f7df71", "#5cd6a9", "#dc7fdc"]


def path(value, label, color, dashed=False):
    p = {
        "value": value,
        "enabled": True,
        "timestampMethod": "receiveTime",
        "label": label,
        "color": color,
    }
    if dashed:
        p["lineSize"] = 1
    return p


def plot(title, paths, y_label):
    return {
        "title": title,
        "paths": paths,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "followingViewWidth": 10,
        "sidebarDimension": 240,
        "yAxisLabel": y_label,
    }


def layout(robot, prefix, joints):
    js = f"/{prefix}/JOINT_STATE"
    sp = f"/{prefix}/SETPOINT"
    drv = f"/{prefix}/STATUS/driver"
    positions = []
    efforts = []
    for i, name in enumerate(joints):
        c = COLORS[i % len(COLORS)]
        positions.append(path(f"{js}.position[{i}]", f"{name} actual", c))
        positions.append(path(f"{sp}.q[{i}]", f"{name} desired", c, dashed=True))
        efforts.append(path(f"{js}.effort[{i}]", name, c))
    status = [
        path(f"{drv}.mode", "driver mode", COLORS[0]),
        path(f"{drv}.faults", "driver faults", COLORS[1]),
    ] + [path(f"{js}.status[{i}]", f"{name} status bits", COLORS[(i + 2) % len(COLORS)]) for i, name in enumerate(joints)]
    effort_unit = "N (axle), N·m" if robot == "balancer" else "N·m"
    position_unit = "m (x), rad" if robot == "balancer" else "rad"
    ids = {
        "3d": f"3D!{robot}",
        "pos": f"Plot!{robot}-positions",
        "eff": f"Plot!{robot}-efforts",
        "st": f"Plot!{robot}-status",
        "mode": f"StateTransitions!{robot}-mode",
        "raw": f"RawMessages!{robot}-bridge",
    }
    config = {
        ids["3d"]: {
            "cameraState": {
                "distance": 2.5 if robot != "ur5e" else 3.0,
                "perspective": True,
                "phi": 60,
                "thetaOffset": 45,
                "target": [0, 0, 0.3],
                "targetOffset": [0, 0, 0],
                "targetOrientation": [0, 0, 0, 1],
                "fovy": 45,
                "near": 0.01,
                "far": 500,
            },
            "followMode": "follow-none",
            "scene": {"enableStats": False},
            "transforms": {},
            "topics": {
                f"/{prefix}/robot_description": {"visible": True},
                f"/{prefix}/TRANSFORMS": {"visible": True},
            },
            "layers": {
                f"grid-{robot}": {
                    "visible": True,
                    "frameLocked": True,
                    "label": "Grid",
                    "instanceId": f"grid-{robot}",
                    "layerId": "foxglove.Grid",
                    "size": 4,
                    "divisions": 20,
                    "lineWidth": 1,
                    "color": "#248eff",
                    "position": [0, 0, 0],
                    "rotation": [0, 0, 0],
                }
            },
            "publish": {"type": "point"},
        },
        ids["pos"]: plot(f"{robot}: joint positions, desired (thin) and actual", positions, position_unit),
        ids["eff"]: plot(f"{robot}: joint efforts", efforts, effort_unit),
        ids["st"]: plot(f"{robot}: driver mode, faults and joint status bits", status, ""),
        ids["mode"]: {
            "paths": [{"value": f"{drv}.mode_name", "timestampMethod": "receiveTime", "label": "driver mode"}],
            "isSynced": True,
        },
        ids["raw"]: {"topicPath": f"/{prefix}/STATUS/foxglove", "diffEnabled": False, "expansion": "all"},
    }
    tree = {
        "direction": "row",
        "splitPercentage": 40,
        "first": {
            "direction": "column",
            "splitPercentage": 65,
            "first": ids["3d"],
            "second": ids["raw"],
        },
        "second": {
            "direction": "column",
            "splitPercentage": 40,
            "first": ids["pos"],
            "second": {
                "direction": "column",
                "splitPercentage": 50,
                "first": ids["eff"],
                "second": {"direction": "row", "splitPercentage": 60, "first": ids["st"], "second": ids["mode"]},
            },
        },
    }
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": tree,
    }


def main():
    out = pathlib.Path("config/foxglove")
    out.mkdir(parents=True, exist_ok=True)
    for robot, (prefix, joints) in ROBOTS.items():
        text = json.dumps(layout(robot, prefix, joints), indent=2, ensure_ascii=False) + "\n"
        (out / f"{robot}.json").write_text(text)
        print(f"wrote {out / (robot + '.json')}")


if __name__ == "__main__":
    main()
