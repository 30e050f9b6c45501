# Suite: bimanual: gym-aloha's insertion scene: the right arm picks the peg, the left arm the
# socket, and the peg goes into the socket until it touches the pin.
type: AlohaTask
name: aloha_insertion
suite: bimanual
description: (gym-aloha scene) Insert the red peg into the blue socket, one object per arm.
scene: insertion
instructions: [insert the peg into the socket]
horizon: 500
cameras: [top]
