"""Find the four legs of a URDF, label them LF, RF, RH, LH and find which way the robot faces.

A leg is a chain of three revolute joints (continuous ones count: the importer gives those
without limits the servo's travel before the legs are looked for) from the base
link to a foot, with only fixed joints between them: hip roll, shoulder pitch, knee pitch.
The hip roll axis lies along the body's forward axis, so the hips' axes give the forward line
(the base frame's x or y, z up); which end is the front comes from the joint names, or from a
given ``forward``. Labels come from the names when they fit the hip positions (in some facing
direction); otherwise from the hip positions. A given joint map overrides both.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from app.model.geometry import JOINTS, LEGS
from app.model.urdf_tree import Joint, UrdfTree
from app.robot_import.errors import RobotImportError
from app.robot_import.names import FRONT, HIND, LEFT, RIGHT, leg_label

FORWARDS = ("+x", "-x", "+y", "-y")
_UP = np.array([0.0, 0.0, 1.0])
_AXIS_TOL = 0.9  # |cos| of the angle between a hip axis and the base's x or y (about 26°)
_SIDE_TOL_M = 1e-4  # a hip closer than this to the middle line has no side


@dataclass(frozen=True, eq=False)
class LegChain:
    """One leg's three moving joints from the base outwards, and its hip in the base frame."""

    joints: tuple[Joint, Joint, Joint]
    hip_xyz_m: np.ndarray  # hip joint origin, base frame, zero pose
    hip_axis: np.ndarray  # hip joint axis, base frame, zero pose

    @property
    def last_link(self) -> str:
        return self.joints[2].child


@dataclass(frozen=True)
class LegLabels:
    """The outcome: leg -> chain, the facing direction and where each came from."""

    chains: dict[str, LegChain]  # LEGS order
    forward: str
    label_source: str  # "names" | "positions" | "map"
    forward_source: str  # "given" | "names" | "map" | "assumed"
    warnings: tuple[str, ...]

    def joint_map(self) -> dict[str, str]:
        return {
            f"{leg}_{role}": self.chains[leg].joints[k].name
            for leg in LEGS
            for k, role in enumerate(JOINTS)
        }


def forward_vector(forward: str) -> np.ndarray:
    sign = 1.0 if forward[0] == "+" else -1.0
    return sign * (np.array([1.0, 0.0, 0.0]) if forward[1] == "x" else np.array([0.0, 1.0, 0.0]))


def base_rotation(forward: str) -> np.ndarray:
    """The 3x3 turn from the URDF base frame to Trotter's body frame (x forward, y left, z up)."""
    f = forward_vector(forward)
    return np.stack([f, np.cross(_UP, f), _UP])


def choose_base(tree: UrdfTree) -> str:
    """The root, or below it through empty links with one fixed child (``world``, ``base``)."""
    link = tree.root
    for _ in range(len(tree.links)):
        kids = tree.child_joints[link]
        node = tree.links[link]
        empty = (node.inertial is None or node.inertial.mass_kg == 0) and not (
            node.visuals or node.collisions
        )
        if len(kids) == 1 and kids[0].type in ("fixed", "floating") and empty:
            link = kids[0].child
        else:
            break
    return link


def link_poses(tree: UrdfTree, base: str) -> dict[str, np.ndarray]:
    """Every link below ``base`` (and ``base``): its 4x4 pose in the base frame, zero pose."""
    poses = {base: np.eye(4)}
    stack = [base]
    while stack:
        link = stack.pop()
        for joint in tree.child_joints[link]:
            poses[joint.child] = poses[link] @ joint.origin
            stack.append(joint.child)
    return poses


def _moving_below(tree: UrdfTree, link: str) -> list[Joint]:
    """The first moving joints below ``link``, through fixed joints only."""
    found: list[Joint] = []
    stack = [link]
    while stack:
        for joint in tree.child_joints[stack.pop()]:
            if joint.moves:
                found.append(joint)
            else:
                stack.append(joint.child)
    return found


def _check_leg_joint(joint: Joint) -> None:
    if joint.type == "prismatic":
        raise RobotImportError(
            f"joint {joint.name}: a prismatic joint cannot be part of a leg "
            "(hip roll, shoulder pitch and knee pitch are all revolute)"
        )
    if joint.type not in ("revolute", "continuous"):
        raise RobotImportError(f"joint {joint.name}: a {joint.type} joint cannot be part of a leg")
    if joint.mimic:
        raise RobotImportError(f"joint {joint.name}: a mimic joint cannot be part of a leg")
    if joint.lower is None or joint.upper is None:
        raise RobotImportError(
            f"joint {joint.name}: a {joint.type} leg joint needs <limit lower=... upper=...>"
            + (" (both, or neither for a full turn)" if joint.type == "continuous" else "")
        )
    if not joint.lower < joint.upper:
        raise RobotImportError(
            f"joint {joint.name}: limit lower {joint.lower} is not below upper {joint.upper}"
        )


def find_chains(tree: UrdfTree, base: str, poses: Mapping[str, np.ndarray]) -> list[LegChain]:
    """Every leg chain from ``base``; refuses a chain that is not three revolute joints."""
    total = len(tree.moving_joints())
    chains: list[LegChain] = []
    for first in _moving_below(tree, base):
        chain = [first]
        while True:
            below = _moving_below(tree, chain[-1].child)
            if not below:
                break
            if len(below) > 1:
                names = ", ".join(j.name for j in below[:3])
                raise RobotImportError(
                    f"link {chain[-1].child}: two moving joints below it ({names}); "
                    "a leg is a single chain of three joints"
                )
            chain.append(below[0])
            if len(chain) > 3:
                break
        for joint in chain[:4]:
            _check_leg_joint(joint)
        if len(chain) != 3:
            names = ", ".join(j.name for j in chain[:4]) + (", …" if len(chain) > 4 else "")
            count = f"{len(chain)}" if len(chain) <= 3 else "more than 3"
            raise RobotImportError(
                f"leg from joint {first.name}: {count} moving joints ({names}); a leg needs 3 "
                f"(hip roll, shoulder pitch, knee pitch); the robot has {total} moving joints, "
                "Trotter needs 12"
            )
        pose = poses[first.parent] @ first.origin
        chains.append(
            LegChain(
                joints=(chain[0], chain[1], chain[2]),
                hip_xyz_m=pose[:3, 3].copy(),
                hip_axis=pose[:3, :3] @ first.axis,
            )
        )
    if len(chains) != 4:
        names = ", ".join(c.joints[0].name for c in chains) or "none"
        raise RobotImportError(
            f"{tree.links[base].name}: {len(chains)} legs found (from joints {names}); Trotter "
            f"needs four legs of three joints (the robot has {total} moving joints)"
        )
    return chains


def _forward_line(chains: list[LegChain]) -> str:
    """'x' or 'y': the base axis the hip roll axes lie along."""
    axes = np.abs(np.stack([c.hip_axis for c in chains]))
    line = "x" if axes[:, 0].sum() >= axes[:, 1].sum() else "y"
    k = 0 if line == "x" else 1
    for chain, axis in zip(chains, axes, strict=True):
        if axis[2] > 0.5:
            raise RobotImportError(
                f"joint {chain.joints[0].name}: the first joint of a leg turns about "
                f"{np.round(chain.hip_axis, 3).tolist()} (up); a leg's first joint must roll "
                "about the body's forward axis"
            )
        if axis[k] < _AXIS_TOL:
            raise RobotImportError(
                f"joint {chain.joints[0].name}: hip axis {np.round(chain.hip_axis, 3).tolist()} "
                f"is not along the base link's {line} axis like the other hips"
            )
    hips = np.stack([c.hip_xyz_m for c in chains])
    spread = np.ptp(hips, axis=0)
    if spread[2] > 0.5 * min(spread[0], spread[1]):
        raise RobotImportError(
            "the four hips are not level in the base link's x-y plane (their heights differ by "
            f"{spread[2]:.3f} m): Trotter needs the base frame's z axis up"
        )
    return line


def _position_labels(chains: list[LegChain], forward: str) -> list[str] | None:
    """Each chain's leg from its hip position when facing ``forward``; None if ambiguous."""
    f = forward_vector(forward)
    left = np.cross(_UP, f)
    hips = np.stack([c.hip_xyz_m for c in chains])
    along = hips @ f - np.mean(hips @ f)
    across = hips @ left - np.mean(hips @ left)
    if np.any(np.abs(along) < _SIDE_TOL_M) or np.any(np.abs(across) < _SIDE_TOL_M):
        return None
    labels = [
        ("L" if a > 0 else "R") + ("F" if b > 0 else "H")
        for a, b in zip(across, along, strict=True)
    ]
    return labels if sorted(labels) == sorted(LEGS) else None


def _forward_votes(chains: list[LegChain], line: str, votes: list[set[str]]) -> dict[str, int]:
    """How many of the names' end and side words point to each facing direction."""
    k = 0 if line == "x" else 1
    hips = np.stack([c.hip_xyz_m for c in chains])
    along = hips[:, k] - hips[:, k].mean()
    across = hips[:, 1 - k] - hips[:, 1 - k].mean()
    found: dict[str, int] = {}

    def add(direction: str) -> None:
        found[direction] = found.get(direction, 0) + 1

    for vote, a, c in zip(votes, along, across, strict=True):
        ends = vote & {FRONT, HIND}
        sides = vote & {LEFT, RIGHT}
        if len(ends) == 1 and abs(a) >= _SIDE_TOL_M:
            front_positive = (a > 0) == (FRONT in ends)
            add(("+" if front_positive else "-") + line)
        if len(sides) == 1 and abs(c) >= _SIDE_TOL_M:
            left_positive = (c > 0) == (LEFT in sides)
            # Facing +x, left is +y; facing +y, left is -x.
            positive = left_positive if line == "x" else not left_positive
            add(("+" if positive else "-") + line)
    return found


def _names_of(chain: LegChain) -> list[str]:
    names = []
    for joint in chain.joints:
        names += [joint.name, joint.child]
    return names


def _map_labels(
    chains: list[LegChain], joint_map: Mapping[str, str], tree: UrdfTree
) -> dict[int, str]:
    """Chain index -> leg from a (possibly partial) joint map, checked joint by joint."""
    where: dict[str, tuple[int, int]] = {}
    for i, chain in enumerate(chains):
        for k, joint in enumerate(chain.joints):
            where[joint.name] = (i, k)
    assigned: dict[int, str] = {}
    taken: dict[str, int] = {}
    for key, value in joint_map.items():
        leg, _, role = key.partition("_") if isinstance(key, str) else ("", "", "")
        if leg not in LEGS or role not in JOINTS:
            raise RobotImportError(
                f"map: {key!r} is not one of LF_hip … LH_knee (legs LF, RF, RH, LH; joints "
                "hip, shoulder, knee)"
            )
        if not isinstance(value, str) or value not in tree.joints:
            raise RobotImportError(f"map: {key}: {value!r} is not a joint of the URDF")
        if value not in where:
            raise RobotImportError(f"map: {key}: joint {value} is not one of the legs' joints")
        i, k = where[value]
        if k != JOINTS.index(role):
            raise RobotImportError(
                f"map: {key}: joint {value} is the {JOINTS[k]} (joint {k + 1} from the base) of "
                f"its leg, not the {role}"
            )
        if assigned.get(i, leg) != leg:
            raise RobotImportError(
                f"map: {key}: joint {value} is on the leg already mapped as {assigned[i]}"
            )
        if taken.get(leg, i) != i:
            raise RobotImportError(f"map: {key}: {leg} is already mapped to another leg")
        assigned[i] = leg
        taken[leg] = i
    return assigned


def label_legs(
    tree: UrdfTree,
    chains: list[LegChain],
    forward: str | None = None,
    joint_map: Mapping[str, str] | None = None,
) -> LegLabels:
    """Label the four chains and find the facing direction (see the module docstring)."""
    if forward is not None and forward not in FORWARDS:
        raise RobotImportError(f"forward {forward!r}: use one of {', '.join(FORWARDS)}")
    warnings: list[str] = []
    line = _forward_line(chains)
    if forward is not None and forward[1] != line:
        raise RobotImportError(
            f"forward {forward} is across the hip roll axes, which lie along the base link's "
            f"{line} axis: the robot faces +{line} or -{line}"
        )
    mapped = _map_labels(chains, joint_map or {}, tree)
    named = [leg_label(_names_of(c)) for c in chains]
    name_labels = [label for label, _ in named]
    name_votes = [found for _, found in named]

    if len(mapped) == 4:
        labels = [mapped[i] for i in range(4)]
        label_source = "map"
        if forward is None:
            forward, forward_source = _forward_from_labels(chains, labels, line, warnings)
        else:
            forward_source = "given"
        fits = _position_labels(chains, forward)
        if fits is not None and fits != labels:
            warnings.append(
                f"map: with forward {forward} the hip positions put the legs as "
                f"{_describe(chains, fits)}, not as mapped"
            )
        return _result(chains, labels, forward, label_source, forward_source, warnings)

    name_legs = [label for label in name_labels if label is not None]
    if len(name_legs) == 4 and sorted(name_legs) == sorted(LEGS) and not mapped:
        fitting = [f for f in (f"+{line}", f"-{line}") if _position_labels(chains, f) == name_legs]
        if forward is not None:
            if _position_labels(chains, forward) == name_legs:
                return _result(chains, name_legs, forward, "names", "given", warnings)
            warnings.append(
                f"the joint names do not fit the hip positions facing {forward}; "
                "the legs are labelled from the positions"
            )
        elif fitting:
            return _result(chains, name_legs, fitting[0], "names", "names", warnings)
        else:
            raise RobotImportError(
                "the joint names do not fit the hip positions in any facing direction (legs "
                f"name_legs {_describe(chains, name_legs)}): give the forward direction and a "
                "joint map"
            )

    if forward is None:
        tally = _forward_votes(chains, line, name_votes)
        ranked = sorted(tally.items(), key=lambda item: -item[1])
        if ranked and (len(ranked) == 1 or ranked[0][1] > ranked[1][1]):
            forward, forward_source = ranked[0][0], "names"
            if len(ranked) > 1:
                warnings.append(
                    f"the joint names mostly say the robot faces {forward}, some say "
                    f"{ranked[1][0]}; using {forward}"
                )
        else:
            forward, forward_source = f"+{line}", "assumed"
            warnings.append(
                f"the joint names do not tell which way the robot faces; assumed {forward} "
                "(give the forward direction if it faces the other way)"
            )
    else:
        forward_source = "given"
    positions = _position_labels(chains, forward)
    if positions is None:
        raise RobotImportError(
            "the hip positions do not make two front, two hind, two left and two right legs "
            f"({_describe_hips(chains)}): give a joint map"
        )
    if mapped:
        for i, leg in mapped.items():
            if positions[i] != leg:
                raise RobotImportError(
                    f"map: {leg} is mapped to the leg of joint {chains[i].joints[0].name}, which "
                    f"the hip positions make {positions[i]}: give all 12 joints in the map"
                )
        label_source = "map"
    else:
        label_source = "positions"
        for chain, label, vote in zip(chains, positions, name_votes, strict=True):
            if vote and not _fits(label, vote):
                warnings.append(
                    f"joint {chain.joints[0].name}: its name suggests another leg than {label}, "
                    "which its hip position gives"
                )
    return _result(chains, positions, forward, label_source, forward_source, warnings)


def _fits(label: str, vote: set[str]) -> bool:
    side, end = label[0], label[1]
    return not ({LEFT, RIGHT} - {side}) & vote and not ({FRONT, HIND} - {end}) & vote


def _forward_from_labels(
    chains: list[LegChain], labels: list[str], line: str, warnings: list[str]
) -> tuple[str, str]:
    k = 0 if line == "x" else 1
    hips = np.stack([c.hip_xyz_m for c in chains])
    front = np.array([label[1] == "F" for label in labels])
    gap = hips[front, k].mean() - hips[~front, k].mean()
    if abs(gap) < _SIDE_TOL_M:
        warnings.append(f"map: the front and hind hips are level; assumed forward +{line}")
        return f"+{line}", "assumed"
    return ("+" if gap > 0 else "-") + line, "map"


def _describe(chains: list[LegChain], labels: list[str]) -> str:
    return ", ".join(f"{c.joints[0].name}={label}" for c, label in zip(chains, labels, strict=True))


def _describe_hips(chains: list[LegChain]) -> str:
    return ", ".join(f"{c.joints[0].name} at {np.round(c.hip_xyz_m, 3).tolist()}" for c in chains)


def _result(
    chains: list[LegChain],
    labels: list[str],
    forward: str,
    label_source: str,
    forward_source: str,
    warnings: list[str],
) -> LegLabels:
    by_leg = {label: chain for chain, label in zip(chains, labels, strict=True)}
    return LegLabels(
        chains={leg: by_leg[leg] for leg in LEGS},
        forward=forward,
        label_source=label_source,
        forward_source=forward_source,
        warnings=tuple(warnings),
    )
