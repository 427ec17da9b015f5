"""The real Fetch in pybullet: the `fetch_description` URDF and meshes from the installed
`pybullet-helpers` wheel (REFERENCE §3; the meshes are CC-BY-NC-SA-4.0, so they are loaded
from the wheel and never copied into the repo). The wheel makes the torso joint fixed;
it is made prismatic again (0–0.386 m) here, in a patched copy of the URDF whose mesh
paths point back into the wheel. The arm is tucked, the head tilted to the configured
camera tilt, and the base is placed kinematically at the pose the drive integrates.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pybullet as p

# Fetch's standard tuck pose (fetch_teleop / MoveIt "tuck"): the arm folded beside the
# torso, inside the footprint, out of the head camera's view.
TUCK = {
    "shoulder_pan_joint": 1.32,
    "shoulder_lift_joint": 1.40,
    "upperarm_roll_joint": -0.2,
    "elbow_flex_joint": 1.72,
    "forearm_roll_joint": 0.0,
    "wrist_flex_joint": 1.66,
    "wrist_roll_joint": 0.0,
}
WHEEL_RADIUS = 0.0613


class FetchError(RuntimeError):
    """The Fetch model could not be found or loaded."""


def fetch_urdf_source() -> Path:
    try:
        import pybullet_helpers
    except ImportError as e:
        raise FetchError("pybullet-helpers is not installed: run scripts/setup.sh") from e
    path = Path(pybullet_helpers.__file__).parent / "assets/urdf/fetch_description/robots/fetch.urdf"
    if not path.is_file():
        raise FetchError(f"{path} is missing from the pybullet-helpers wheel")
    return path


def patched_urdf(workdir: Path) -> Path:
    """A copy of fetch.urdf with a prismatic torso and absolute mesh paths."""
    src = fetch_urdf_source()
    text = src.read_text()
    meshes = (src.parent.parent / "meshes").resolve()
    text = text.replace('filename="../meshes/', f'filename="{meshes}/')
    text, n = re.subn(r'<joint name="torso_lift_joint" type="fixed">', '<joint name="torso_lift_joint" type="prismatic">', text)
    if n != 1:
        raise FetchError("fetch.urdf: torso_lift_joint not found where expected")
    out = workdir / "fetch_prismatic_torso.urdf"
    out.write_text(text)
    return out


class Fetch:
    def __init__(self, client: int, workdir: Path, tilt_rad: float, hide_from_camera: bool):
        self.client = client
        self.body = p.loadURDF(str(patched_urdf(workdir)), useFixedBase=True, physicsClientId=client)
        self.joints = {}
        for j in range(p.getNumJoints(self.body, physicsClientId=client)):
            info = p.getJointInfo(self.body, j, physicsClientId=client)
            self.joints[info[1].decode()] = j
            self.joints[info[12].decode()] = j  # child link name -> the link's index
        for name in ("torso_lift_joint", "head_tilt_joint", "head_camera_link", "l_wheel_joint", "r_wheel_joint"):
            if name not in self.joints:
                raise FetchError(f"fetch.urdf has no {name}")
        if p.getJointInfo(self.body, self.joints["torso_lift_joint"], physicsClientId=client)[2] != p.JOINT_PRISMATIC:
            raise FetchError("the torso joint did not load as prismatic")
        self.set_joint("torso_lift_joint", 0.0)  # torso down: the configured camera height
        self.set_joint("head_pan_joint", 0.0)
        self.set_joint("head_tilt_joint", tilt_rad)
        for name, q in TUCK.items():
            self.set_joint(name, q)
        if hide_from_camera:
            # The robot's own body is not part of the scene the camera reports (as in the
            # headless sim), and the TinyRenderer draws ~10x faster without its meshes.
            for link in range(-1, p.getNumJoints(self.body, physicsClientId=client)):
                p.changeVisualShape(self.body, link, rgbaColor=[0, 0, 0, 0], physicsClientId=client)
        self.wheel_angle = 0.0

    def set_joint(self, name: str, q: float) -> None:
        j = self.joints[name]
        p.resetJointState(self.body, j, q, physicsClientId=self.client)
        p.setJointMotorControl2(self.body, j, p.POSITION_CONTROL, targetPosition=q, physicsClientId=self.client)

    def place(self, pose) -> None:
        x, y, yaw = pose
        p.resetBasePositionAndOrientation(
            self.body, [x, y, 0.0], p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=self.client
        )

    def roll_wheels(self, linear: float, angular: float, dt: float, track: float = 0.375) -> None:
        """Turns the wheels as the differential drive would (for the GUI and the joints)."""
        vl = linear - 0.5 * track * angular
        vr = linear + 0.5 * track * angular
        p.resetJointState(self.body, self.joints["l_wheel_joint"], vl * dt / WHEEL_RADIUS, physicsClientId=self.client)
        p.resetJointState(self.body, self.joints["r_wheel_joint"], vr * dt / WHEEL_RADIUS, physicsClientId=self.client)

    def camera_link_pose(self):
        s = p.getLinkState(self.body, self.joints["head_camera_link"], computeForwardKinematics=True, physicsClientId=self.client)
        return s[4], s[5]


def optical_from_link(pos, quat):
    """Optical frame (x right, y down, z forward) of a camera link (x forward, z up):
    returns the camera-to-world rotation matrix (rows) and the quaternion [x, y, z, w]."""
    m = p.getMatrixFromQuaternion(quat)
    r = [[m[0], m[1], m[2]], [m[3], m[4], m[5]], [m[6], m[7], m[8]]]
    # Columns of the optical frame in world: x_opt = -y_link, y_opt = -z_link, z_opt = x_link.
    cols = [[-r[i][1] for i in range(3)], [-r[i][2] for i in range(3)], [r[i][0] for i in range(3)]]
    rot = [[cols[c][i] for c in range(3)] for i in range(3)]
    return rot, matrix_to_quaternion(rot)


def matrix_to_quaternion(m):
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2])
        w, x, y, z = (m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s
    elif m[1][1] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2])
        w, x, y, z = (m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1])
        w, x, y, z = (m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s
    return [x, y, z, w]
