"""The arm as other tools and the timing see its physics, made from the arm model file:
its MuJoCo model (:mod:`.mjcf`, with the task's scene), its URDF (:mod:`.urdf`) and its
inverse dynamics with the servos' speed-torque line (:mod:`.dynamics`). Above the model,
the kinematics and the collision geometry, which these read; below the stages that use
them (timing, verification, the emulated arm, control)."""
