"""Small synthetic URDFs written by the tests (no vendor files): chains, grippers, bad inertias.

Each function returns the URDF text; the tests write it into their temporary folder.
Lengths [m], masses [kg], inertias [kg m^2].
"""

from __future__ import annotations


def rod_inertial(mass: float, length: float, radius: float = 0.02, axis: str = "z",
                 mass_override: float | None = None, inertia_override: float | None = None
                 ) -> str:
    """An <inertial> of a solid cylinder of ``length`` along ``axis``, its centre at mid-length."""
    m = mass if mass_override is None else mass_override
    i_long = 0.5 * mass * radius ** 2
    i_tr = mass * (3 * radius ** 2 + length ** 2) / 12.0
    ix, iy, iz = {"x": (i_long, i_tr, i_tr), "y": (i_tr, i_long, i_tr),
                  "z": (i_tr, i_tr, i_long)}[axis]
    if inertia_override is not None:
        ix = iy = iz = inertia_override
    off = {"x": f"{length / 2} 0 0", "y": f"0 {length / 2} 0", "z": f"0 0 {length / 2}"}[axis]
    return (f'<inertial><origin xyz="{off}"/><mass value="{m}"/>'
            f'<inertia ixx="{ix}" ixy="0" ixz="0" iyy="{iy}" iyz="0" izz="{iz}"/></inertial>')


def chain(n: int, *, name: str = "chain", length: float = 0.2, masses=None,
          joint_type: str = "revolute", axis: str = "1 0 0", lower: float = -2.5,
          upper: float = 2.5, effort: float = 100.0, velocity: float = 5.0,
          tip: str | None = "tip", extra_links: str = "", visual: str = "") -> str:
    """A serial chain of ``n`` links along z, joints about ``axis`` (default x: a yz-planar arm).

    ``tip`` adds a massless fixed frame at the last link's end; ``extra_links`` is appended
    inside <robot> (more links/joints); ``visual`` goes into every link.
    """
    masses = [1.0] * n if masses is None else list(masses)
    out = [f'<robot name="{name}">', '<link name="base"/>']
    parent = "base"
    limit_attrs = f'effort="{effort}" velocity="{velocity}"'
    if joint_type != "continuous":
        limit_attrs = f'lower="{lower}" upper="{upper}" ' + limit_attrs
    for i in range(n):
        link = f"link{i + 1}"
        z = 0.1 if i == 0 else length
        out.append(f'<link name="{link}">{rod_inertial(masses[i], length)}{visual}</link>')
        out.append(f'<joint name="j{i + 1}" type="{joint_type}"><parent link="{parent}"/>'
                   f'<child link="{link}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
                   f'<limit {limit_attrs}/></joint>')
        parent = link
    if tip is not None:
        out.append(f'<link name="{tip}"/>')
        out.append(f'<joint name="{tip}_joint" type="fixed"><parent link="{parent}"/>'
                   f'<child link="{tip}"/><origin xyz="0 0 {length}"/></joint>')
    out.append(extra_links)
    out.append("</robot>")
    return "\n".join(out)


def gripper(parent: str, *, at: float = 0.2, finger_mass: float = 0.05,
            with_tcp: bool = True) -> str:
    """Two prismatic fingers (joints ``finger_left``, ``finger_right``) on ``parent``'s end,
    a hand link between, and a massless ``tcp`` frame between the fingers (``with_tcp``)."""
    hand = rod_inertial(0.3, 0.05)
    fin = rod_inertial(finger_mass, 0.04, radius=0.005)
    parts = [
        f'<link name="hand">{hand}</link>',
        f'<joint name="hand_joint" type="fixed"><parent link="{parent}"/><child link="hand"/>'
        f'<origin xyz="0 0 {at}"/></joint>',
    ]
    for side, sign in (("left", 1), ("right", -1)):
        parts.append(f'<link name="{side}_finger_link">{fin}</link>')
        parts.append(
            f'<joint name="finger_{side}" type="prismatic"><parent link="hand"/>'
            f'<child link="{side}_finger_link"/><origin xyz="0 0 0.05"/>'
            f'<axis xyz="0 {sign} 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/>'
            "</joint>")
    if with_tcp:
        parts.append('<link name="tcp"/>')
        parts.append('<joint name="tcp_joint" type="fixed"><parent link="hand"/>'
                     '<child link="tcp"/><origin xyz="0 0 0.09"/></joint>')
    return "\n".join(parts)


def fixed_link(parent: str, name: str, *, mass: float, inertia: float, at: float = 0.1) -> str:
    """A link fixed to ``parent`` with the given mass [kg] and diagonal inertia [kg m^2]."""
    return (f'<link name="{name}"><inertial><mass value="{mass}"/><inertia ixx="{inertia}" '
            f'ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"/></inertial></link>'
            f'<joint name="{name}_joint" type="fixed"><parent link="{parent}"/>'
            f'<child link="{name}"/><origin xyz="0 0 {at}"/></joint>')


def spatial(text: str) -> str:
    """A chain of :func:`chain` made spatial: its first joint turns about z."""
    return text.replace('<origin xyz="0 0 0.1"/><axis xyz="1 0 0"/>',
                        '<origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>', 1)
