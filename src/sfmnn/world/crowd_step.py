"""One integration step of many walkers (the crowds' and the periodic corridor's): attraction toward
e_d, walls and the forces between pedestrians (sfmnn.world.social), integrated by
sfmnn.world.physics.friction_step, which takes the contact law's sliding friction implicitly (stable
in dense counterflow at 0.01 s; tests/test_crowd_validation.py) and is semi_implicit_step itself
when nobody touches anyone."""

from sfmnn.world.physics import WallParams, attraction_force, friction_step, wall_force
from sfmnn.world.social import BodyContact, social_acceleration_m_s2


def crowd_step(x, u, e_d, e, neighbours, v_d, tau, mass, radius, walls, wall: WallParams, anisotropic, body: BodyContact | None, h,
               period_x_m: float | None = None, extra_m_s2=None):
    """(x', u') (N, 2) m, m/s one step of h s later, from positions x and velocities u (N, 2); e_d the
    desired directions, e the directions of motion (N, 2) (both held by the caller); neighbours, the
    laws and period_x_m as sfmnn.world.social.social_acceleration_m_s2 takes them; v_d, tau, mass,
    radius (N,); walls (W, 2, 2) m with their law (each walker's own radius); extra_m_s2: None or
    more acceleration (N, 2) m/s^2 (a robot's push, sfmnn.world.robot), explicit like the others."""
    f, (wxx, wxy, wyy) = wall_force(x, u, walls, wall, radius, with_friction=True)
    a = (attraction_force(u, e_d, v_d, tau, mass) + f) / mass[:, None]
    social, (kxx, kxy, kyy) = social_acceleration_m_s2(x, u, e, neighbours, mass, radius, anisotropic, body, period_x_m,
                                                       with_friction=True)
    a = a + social if extra_m_s2 is None else a + social + extra_m_s2
    return friction_step(x, u, a, (kxx + wxx / mass, kxy + wxy / mass, kyy + wyy / mass), h)


__all__ = ["crowd_step"]
