/* The null-space objectives called from Python (redundpost/solver/objectives/; the maths in objectives.h). */
#include "objectives.h"

RP_EXPORT void rp_nullspace_step(double h, const double *q, int64_t nq, const double *J, const double *P,
                                 double target, double *out)
{
    rp_obj_nullspace_step(h, q, nq, J, P, target, out);
}

RP_EXPORT void rp_posture_add(double h, const double *q, int64_t nq, const double *J, const double *P, double *out)
{
    rp_obj_posture_add(h, q, nq, J, P, out);
}

RP_EXPORT void rp_joint_limits_add(double h, const double *q, int64_t nq, const double *J, const double *P,
                                   double *out)
{
    rp_obj_joint_limits_add(h, q, nq, J, P, out);
}

RP_EXPORT void rp_singularity_add(double h, const double *q, int64_t nq, const double *J, const double *P,
                                  double *out)
{
    rp_obj_singularity_add(h, q, nq, J, P, out);
}

RP_EXPORT double rp_log_manipulability_gradient(const double *J, int64_t nq, const double *winv, double *grad)
{
    return rp_obj_log_manipulability_gradient(J, nq, winv, grad);
}

RP_EXPORT void rp_clearance_add(double h, const double *q, int64_t nq, const double *J, const double *P, double *out)
{
    rp_obj_clearance_add(h, q, nq, J, P, out);
}
