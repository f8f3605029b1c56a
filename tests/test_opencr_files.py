"""OpenCR-MuJoCo files: the config importer (field mapping on both shipped v4 configs and on
modular / per-segment configs) and the recording reader (servo map, units, marker, bad files)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import cr_jax as cr

DATA = cr.opencr_example_dir()
CONFIGS = ("ftdcr_v4_sysid.json", "ftdcr_v4_sysid_0326.json")


@pytest.mark.parametrize("name", CONFIGS)
def test_v4_configs_import_with_their_geometry(name):
    cfg = json.loads((DATA / name).read_text())
    imported = cr.read_opencr_config(DATA / name)
    robot = imported.robot
    assert robot.n_disks == 30 and robot.n_cables == 9
    assert robot.tie_disk == (10,) * 3 + (20,) * 3 + (30,) * 3
    spacing = np.asarray(robot.segment_length)
    np.testing.assert_allclose(spacing[[0, 10, 20]], [0.006, 0.00625, 0.0064], rtol=1e-15)
    np.testing.assert_allclose(spacing.sum(), 0.1865, rtol=1e-14)
    ei = 50e9 * math.pi / 4 * 0.0005**4
    np.testing.assert_allclose(np.asarray(robot.bending_stiffness), ei, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(robot.shear_modulus), 50e9 / 2.6, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(robot.hole_radius), 0.0045)
    angles = [cfg["seg_offsets"][s] + 2 * math.pi * i / 3 + cfg["tendon_angle_deltas"][s][i]
              for s in range(3) for i in range(3)]
    np.testing.assert_allclose(np.asarray(robot.hole_angle), angles, rtol=1e-15)
    props = cfg["actuator_properties"]
    kp = props.get("tendon_kp_array", [props["tendon_kp"]] * 9)
    rest = np.repeat([0.06, 0.1225, 0.1865], 3)
    np.testing.assert_allclose(np.asarray(robot.tendon_stiffness), np.asarray(kp) * rest,
                               rtol=1e-12)
    np.testing.assert_allclose(imported.pretension, props["tendon_pretension"])
    np.testing.assert_array_equal(np.asarray(robot.gravity), 0.0)  # "gravity": "0 0 0"
    assert any(d.startswith("joints_per_link") for d in imported.dropped)


def test_kp_scaling_and_modular_and_per_segment_configs_import():
    base = json.loads((DATA / CONFIGS[0]).read_text())
    scaled = dict(base, actuator_properties=dict(base["actuator_properties"],
                                                 tendon_kp_scale_factor=3.0))
    k = np.asarray(cr.read_opencr_config(scaled).robot.tendon_stiffness)
    # inverse_length: the base segment's kp x 3, the tip's x 1, linear between.
    np.testing.assert_allclose(k[[0, 3, 6]] / np.array([0.06, 0.1225, 0.1865]),
                               [21000.0, 14000.0, 7000.0], rtol=1e-12)
    materials = [dict(base["material_properties"], youngs_modulus=e) for e in (1e9, 2e9, 3e9)]
    per_seg = cr.read_opencr_config(dict(base, material_properties_per_segment=materials))
    np.testing.assert_allclose(np.asarray(per_seg.robot.youngs_modulus)[[0, 15, 29]],
                               [1e9, 2e9, 3e9])
    soft = {"length": 0.04, "num_links": 4, "material_properties": {
        "density": 1000, "youngs_modulus": 1e9, "outer_radius": 0.001}}
    stiff = dict(soft, num_links=2, material_properties=dict(soft["material_properties"],
                                                             youngs_modulus=2e11))
    modular = {"modular": True, "num_segments": 2, "radius": 0.01,
               "module_library": {"soft": soft, "stiff": stiff},
               "segments": [{"modules": ["stiff", "soft"],
                             "actuation": {"number_of_tendons": 4, "distance_to_backbone": 0.01}},
                            {"modules": ["soft"],
                             "actuation": {"number_of_tendons": 3, "distance_to_backbone": 0.008}}],
               "actuator_properties": {"tendon_kp": 2000.0, "tendon_pretension": 0.5},
               "gravity": "0 0 -9.81", "mounting": {"world_euler": "0 3.141592653589793 0"}}
    imp = cr.read_opencr_config(modular)
    r = imp.robot
    assert r.n_disks == 10 and r.tie_disk == (6,) * 4 + (10,) * 3
    np.testing.assert_allclose(np.asarray(r.segment_length), [0.02] * 2 + [0.01] * 8)
    np.testing.assert_allclose(np.asarray(r.youngs_modulus), [2e11] * 2 + [1e9] * 8)
    np.testing.assert_allclose(np.asarray(r.tendon_stiffness), [2000 * 0.08] * 4
                               + [2000 * 0.12] * 3, rtol=1e-12)
    # Hung upside down (rotated by pi about y): gravity points along +z of the base frame.
    np.testing.assert_allclose(np.asarray(r.gravity), [0.0, 0.0, 9.81], atol=1e-12)
    np.testing.assert_allclose(imp.pretension, 0.5)


@pytest.mark.parametrize("change, message", [
    ({"actuation_mode": "direct_torque"}, "only tendon-driven"),
    ({"num_segments": 4}, "segment 4"),
    ({"material_properties": {"youngs_modulus": -1.0}}, "youngs_modulus > 0"),
    ({"gravity": "0 0"}, "three numbers"),
])
def test_bad_configs_get_one_line_errors(change, message):
    cfg = dict(json.loads((DATA / CONFIGS[0]).read_text()), **change)
    with pytest.raises(ValueError, match=message) as err:
        cr.read_opencr_config(cfg)
    assert "\n" not in str(err.value)


def test_session_reader_maps_servos_units_and_splits():
    session = cr.read_opencr_session(DATA)
    kp = session.keypoints
    assert kp.servo_ids == (4, 3, 9, 5, 2, 8, 6, 1, 7)
    assert kp.displacements.shape == (2063, 9) and session.train.sum() == 1620
    assert session.val.sum() == 443 and not np.any(session.train & session.val)
    # Val follows train in time; the rows are in time order.
    assert kp.time[session.val].min() > kp.time[session.train].max()
    first = (DATA / "tdcr_sysid_20260511-183002_train.csv").read_text().splitlines()[1]
    fields = first.split(",")
    np.testing.assert_allclose(kp.displacements[0, 0], 1e-3 * float(fields[2]))  # servo_4 mm
    np.testing.assert_allclose(kp.tip[0], 1e-3 * np.array(fields[-3:], dtype=float))
    # Cable 7 (segment 3) is servo 1: its column is servo_1_mm.
    header = first and (DATA / "tdcr_sysid_20260511-183002_train.csv").read_text().split("\n")[0]
    col = header.split(",").index("servo_1_mm")
    np.testing.assert_allclose(kp.displacements[0, 7], 1e-3 * float(fields[col]))
    assert cr.read_opencr_marker(DATA / "ftdcr_v4_pipeline.json") == pytest.approx(0.008)


def test_bad_recordings_name_file_and_line(tmp_path):
    text = (DATA / "tdcr_sysid_20260511-183002_tendon_pull.csv").read_text().splitlines()
    cases = {
        "number": text[:3] + [text[3].replace(text[3].split(",")[4], "abc", 1)],
        "fields": text[:3] + [",".join(text[3].split(",")[:-1])],
        "order": text[:1] + [text[2], text[1]],
    }
    for name, lines in cases.items():
        path = tmp_path / f"{name}.csv"
        path.write_text("\n".join(lines) + "\n")
        with pytest.raises(ValueError) as err:
            cr.read_opencr_recording(path, servo_ids=(4, 3, 9, 5, 2, 8, 6, 1, 7))
        msg = str(err.value)
        assert msg.startswith(f"{path}:") and "\n" not in msg, msg
    assert ":4:" in str(pytest.raises(ValueError, cr.read_opencr_recording,
                                      tmp_path / "number.csv", (4, 3, 9, 5, 2, 8, 6, 1, 7)).value)
    fields = text[1].split(",")
    fields[1] = "rep1_tendon1_id3_pull"  # cable 1 without cable 0: no servo map
    (tmp_path / "map.csv").write_text("\n".join([text[0], ",".join(fields)]) + "\n")
    with pytest.raises(ValueError, match="expected 0..C-1"):
        cr.read_opencr_recording(tmp_path / "map.csv")
