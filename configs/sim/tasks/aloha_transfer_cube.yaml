# Suite: bimanual: gym-aloha's transfer-cube scene (its published MJCF and ViperX meshes,
# fetched by scripts/bootstrap): the right arm picks the cube and hands it to the left arm.
type: AlohaTask
name: aloha_transfer_cube
suite: bimanual
description: (gym-aloha scene) Hand the red cube from the right arm to the left arm.
scene: transfer_cube
instructions: [transfer the red cube to the left arm]
horizon: 400
cameras: [top]
