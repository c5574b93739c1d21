# Cython declarations of cext/include/pfc_est.h, the onboard state estimator (float32):
# one copy of its C API for the Cython modules of cext.  Macros are declared as values
# so that the numbers come from the header the C is compiled with.
from libc.stdint cimport int32_t, uint32_t, uint64_t

cdef extern from "pfc_est.h":
    ctypedef struct pfc_sens_t:
        float gyro[3]
        float accel[3]
        float mag[3]
        float baro_alt
        float gps_pos[3]
        float gps_vel[3]
        float gps_eph
        float gps_epv
        float gps_yaw
        uint32_t updated
    ctypedef struct pfc_est_output_t:
        float pos[3]
        float vel[3]
        float quat[4]
        float omega[3]
        float gyro_bias[3]
        float accel_bias[3]
        float var_pos[3]
        float var_vel[3]
        float var_att[3]
        float test_ratio_vel
        float test_ratio_pos
        float test_ratio_hgt
        float test_ratio_mag
        uint32_t status
    ctypedef struct pfc_est_params_t:
        float type
        float dt
    ctypedef struct pfc_est_state_t:
        float q[4]
        float v[3]
        float p[3]
        float bg[3]
        float ba[3]
        float P[225]
        float baro_off
        float corr[6]
        int32_t job
        int32_t initialised
        int32_t yaw_aligned
        uint32_t latched

    uint32_t PFC_SENS_IMU, PFC_SENS_MAG, PFC_SENS_BARO, PFC_SENS_GPS, PFC_SENS_GPS_YAW
    int PFC_SENS_NFLOATS, PFC_EST_PARAMS_NFIELDS, PFC_EST_NX, PFC_EST_HIST_LEN, PFC_EST_HIST_DIV
    float PFC_EST_MAX_DELAY
    uint32_t PFC_EST_ATTITUDE, PFC_EST_VELOCITY_HORIZ, PFC_EST_VELOCITY_VERT, PFC_EST_POS_HORIZ_REL
    uint32_t PFC_EST_POS_HORIZ_ABS, PFC_EST_POS_VERT_ABS, PFC_EST_GPS_GLITCH, PFC_EST_ACCEL_ERROR
    uint32_t PFC_EST_ALIGNED, PFC_EST_DIVERGED, PFC_EST_BAD_INPUT, PFC_EST_MAG_REJECT
    uint32_t PFC_EST_HGT_REJECT, PFC_EST_GPS_TIMEOUT, PFC_EST_NUMERIC, PFC_EST_CF_ACTIVE
    uint32_t PFC_EST_GPS_YAW, PFC_EST_GPS_YAW_REJECT
    int PFC_EST_JOB_NONE, PFC_EST_JOB_PRED, PFC_EST_JOB_GPS, PFC_EST_JOB_GPS_POS, PFC_EST_JOB_MAG, PFC_EST_JOB_BARO
    int PFC_EST_JOB_GPS_YAW

    void pfc_est_params_default(pfc_est_params_t *p)
    void pfc_est_reset(pfc_est_state_t *s, const pfc_est_params_t *p)
    uint32_t pfc_est_step(pfc_est_state_t *s, const pfc_est_params_t *p, uint64_t time_usec,
                          const pfc_sens_t *inp, pfc_est_output_t *out)
    uint32_t pfc_est_state_size()
    uint32_t pfc_est_params_size()
    uint32_t pfc_est_sens_size()
    uint32_t pfc_est_output_size()
