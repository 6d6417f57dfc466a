(redundpost sample: one straight line along the rail)
N10 G90 G21 G94
N20 G0 X0 Y0 Z50 A90 B0 C180
N30 G1 X1500 F6000
N40 M30
