# fluxvla::sim — MuJoCo 4 scenes composed with mjSpec, robots, action interfaces, tasks and
# predicates, scripted experts, headless rendering and LeRobot data generation. No libtorch.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
fluxvla_add_library(sim
  SOURCES
    aloha_task.cc
    arm_controller.cc
    datagen.cc
    env.cc
    gl_context.cc
    mujoco_handles.cc
    panda_arm.cc
    pose_ik.cc
    predicates.cc
    renderer.cc
    scene.cc
    sim.cc
    sim_operator.cc
    tabletop_expert.cc
    tabletop_task.cc
  PUBLIC_LIBS fluxvla::core fluxvla::data fluxvla::runtime fluxvla::mujoco Eigen3::Eigen
  PRIVATE_LIBS ${CMAKE_DL_LIBS})
