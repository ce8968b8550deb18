# How far one joint may deviate from its setpoint; 0 = server default, -1 = unlimited.
string name
float64 position  # rad or m
float64 velocity  # rad/s or m/s
float64 acceleration  # rad/s^2 or m/s^2
