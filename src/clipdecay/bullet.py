"""PyBullet's locomotion robots (Hopper, Walker2D, HalfCheetah, Ant), stepped faster with the same numbers.

A PyBullet run is bound by its env step, and most of that step is not the physics: profiling a
Hopper training worker (py-spy) put about 17% of its time in ``stepSimulation`` and about 65% in
``pybullet_envs_gymnasium``'s Python around it. ``WalkerBase.calc_state`` reads each of the
robot's parts (11 on Hopper, the floor included) and each joint with its own PyBullet call, through
``BulletClient.__getattr__`` and a 7-float ``np.array`` per read; ``apply_action`` clips each action
entry with ``np.clip`` on a scalar and sets each motor with its own call.

``speed_up(env)`` gives one env's robot the two methods below instead. They make the same PyBullet
queries in batches (``getLinkStates``, ``getJointStates``, ``setJointMotorControlArray``, one call
per body) and then the same arithmetic, in the same order and dtypes, as pybullet_envs_gymnasium
0.6.0's ``WalkerBase`` (``robot_locomotors.py``), so observations, rewards and terminations are
bit-identical: ``tests/test_bullet.py`` steps the library's env and ours side by side through
resets and compares every value exactly, and ``benchmarks/bullet_speed.py`` checks the same while it
times them (docs/performance.md, "PyBullet: the env step").

Only what was checked is changed: a robot whose class overrides either method (Humanoid, the
flag-run humanoids), or any other version of pybullet_envs_gymnasium, keeps the library's methods.
"""

from __future__ import annotations

import importlib.metadata
import types
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

CHECKED_VERSION = "0.6.0"  # the pybullet_envs_gymnasium whose WalkerBase the methods below reproduce


def _by_body(items: Iterable[Any], index_of: Callable[[Any], int]) -> dict[int, list[tuple[int, int]]]:
    """``{body id: [(position in items, link or joint index), ...]}``, bodies in first-seen order."""
    groups: dict[int, list[tuple[int, int]]] = {}
    for position, item in enumerate(items):
        groups.setdefault(item.bodies[item.bodyIndex], []).append((position, index_of(item)))
    return groups


def _part_positions(robot: Any) -> list[tuple[float, float, float]]:
    """World xyz of every part, in ``robot.parts`` order: what ``BodyPart.current_position`` reads,
    with one ``getLinkStates`` call per body (a base, link index -1, is read as the library does)."""
    import pybullet

    client = robot._p._client
    positions: list[Any] = [None] * len(robot.parts)
    for body, members in _by_body(robot.parts.values(), lambda part: part.bodyPartIndex).items():
        links = [link for _, link in members if link != -1]
        link_states = iter(pybullet.getLinkStates(body, links, physicsClientId=client) if links else ())
        for position, link in members:
            if link == -1:
                positions[position] = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)[0]
            else:
                positions[position] = next(link_states)[0]
    return positions


def _pose(robot: Any, part: Any) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(xyz, quaternion) of one part, as ``BodyPart.get_pose`` reads it."""
    import pybullet

    client = robot._p._client
    body = part.bodies[part.bodyIndex]
    if part.bodyPartIndex == -1:
        return pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
    return pybullet.getLinkState(body, part.bodyPartIndex, physicsClientId=client)[:2]


def _relative_joint_positions(robot: Any) -> list[tuple[float, float]]:
    """``Joint.current_relative_position`` of every ordered joint: position scaled to -1..1 between its
    limits, and 0.1 x its speed; one ``getJointStates`` call per body."""
    import pybullet

    joints = robot.ordered_joints
    relative: list[Any] = [None] * len(joints)
    for body, members in _by_body(joints, lambda joint: joint.jointIndex).items():
        states = pybullet.getJointStates(body, [index for _, index in members], physicsClientId=robot._p._client)
        for (position, _), (angle, speed, *_) in zip(members, states):
            joint = joints[position]
            scaled = 2 * (angle - joint.lowerLimit) / (joint.upperLimit - joint.lowerLimit) - 1.0
            relative[position] = (scaled, 0.1 * speed)
    return relative


def calc_state(self: Any) -> np.ndarray:
    """``WalkerBase.calc_state`` (pybullet_envs_gymnasium 0.6.0) with batched reads; the same
    observation, and the same attributes set on the robot (``body_xyz``, ``body_rpy``, ...)."""
    import pybullet

    j = np.array(_relative_joint_positions(self), dtype=np.float32).flatten()
    # even elements [0::2] position, scaled to -1..+1 between limits; odd elements [1::2] speed
    self.joint_speeds = j[1::2]
    self.joints_at_limit = np.count_nonzero(np.abs(j[0::2]) > 0.99)

    parts_xyz = np.array(_part_positions(self)).flatten()
    body_xyz, body_quaternion = _pose(self, self.robot_body)
    body_xyz = np.array(body_xyz)
    self.body_xyz = (parts_xyz[0::3].mean(), parts_xyz[1::3].mean(), body_xyz[2])  # torso z, as the library
    self.body_real_xyz = body_xyz
    self.body_rpy = pybullet.getEulerFromQuaternion(body_quaternion)
    z = self.body_xyz[2]
    if self.initial_z is None:
        self.initial_z = z
    r, p, yaw = self.body_rpy
    self.walk_target_theta = np.arctan2(self.walk_target_y - self.body_xyz[1], self.walk_target_x - self.body_xyz[0])
    self.walk_target_dist = np.linalg.norm(
        [self.walk_target_y - self.body_xyz[1], self.walk_target_x - self.body_xyz[0]]
    )
    angle_to_target = self.walk_target_theta - yaw

    rot_speed = np.array([[np.cos(-yaw), -np.sin(-yaw), 0], [np.sin(-yaw), np.cos(-yaw), 0], [0, 0, 1]])
    vx, vy, vz = np.dot(rot_speed, self.robot_body.speed())  # the torso's speed in its own frame
    more = np.array(
        [z - self.initial_z, np.sin(angle_to_target), np.cos(angle_to_target), 0.3 * vx, 0.3 * vy, 0.3 * vz, r, p],
        dtype=np.float32,
    )
    return np.clip(np.concatenate([more, j, self.feet_contact]), -5, +5)


def apply_action(self: Any, a: np.ndarray) -> None:
    """``WalkerBase.apply_action``: torque ``power x power_coef x clip(a, -1, 1)`` on every ordered
    joint, set with one ``setJointMotorControlArray`` call per body."""
    import pybullet

    assert np.isfinite(a).all()
    clipped = np.clip(a, -1, +1)
    joints = self.ordered_joints
    for body, members in _by_body(joints, lambda joint: joint.jointIndex).items():
        pybullet.setJointMotorControlArray(
            body,
            [index for _, index in members],
            pybullet.TORQUE_CONTROL,
            forces=[self.power * joints[n].power_coef * float(clipped[n]) for n, _ in members],
            physicsClientId=self._p._client,
        )


def speed_up(env: Any) -> bool:
    """Give ``env``'s locomotion robot the batched ``calc_state`` and ``apply_action`` above, on this
    instance only; True if it did. Any env that is not a pybullet_envs_gymnasium
    ``CHECKED_VERSION`` walker with the base class's two methods is left as it is."""
    from pybullet_envs_gymnasium.robot_locomotors import WalkerBase

    robot = getattr(env.unwrapped, "robot", None)
    if (
        not isinstance(robot, WalkerBase)
        or type(robot).calc_state is not WalkerBase.calc_state
        or type(robot).apply_action is not WalkerBase.apply_action
        or importlib.metadata.version("pybullet_envs_gymnasium") != CHECKED_VERSION
    ):
        return False
    robot.calc_state = types.MethodType(calc_state, robot)
    robot.apply_action = types.MethodType(apply_action, robot)
    return True
