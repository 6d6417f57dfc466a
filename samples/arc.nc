(redundpost sample: two half circles in the XY plane, IJK and R form, a full circle)
N10 G90 G21 G17 G94
N20 G0 X0 Y0 Z20 A90 B0 C180
N30 G2 X400 Y0 I200 J0 F3000
N40 G2 X0 Y0 R200
N50 M30
