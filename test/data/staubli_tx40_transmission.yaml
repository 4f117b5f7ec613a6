# The Staubli TX40's drives (FIGAROH's TX40 example): actuator angle = reduction x joint angle.
# The wrist is coupled: motor 6 turns with joints 5 and 6 (a four-bar linkage, actuator
# reductions [45, 32], joint reductions [1, 1]).
joints: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6]
actuators: [motor_1, motor_2, motor_3, motor_4, motor_5, motor_6]
reduction:
  - [32, 0, 0, 0, 0, 0]
  - [0, 32, 0, 0, 0, 0]
  - [0, 0, 45, 0, 0, 0]
  - [0, 0, 0, -48, 0, 0]
  - [0, 0, 0, 0, 45, 0]
  - [0, 0, 0, 0, 32, 32]
