# control_msgs/JointTolerance (ROS 1): a joint's tolerance in position (rad or m),
# velocity and acceleration; 0 is the controller's default, negative is none.
string name
float64 position
float64 velocity
float64 acceleration
