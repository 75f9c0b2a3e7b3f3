/* One engine frame: the channels of DESIGN.md at one control period, with
 * time in Unix seconds (plant time mapped onto the start of the run). */
#ifndef TORSION_FRAME_H
#define TORSION_FRAME_H

/* X-macro: channel name, unit, field. The order is the storage order. */
#define FRAME_CHANNELS(XX)                                                                         \
    XX(motor_speed_rpm, "rpm")                                                                     \
    XX(tool_speed_rpm, "rpm")                                                                      \
    XX(motor_torque_Nm, "N m")                                                                     \
    XX(load_torque_Nm, "N m")                                                                      \
    XX(shaft_in_torque_Nm, "N m")                                                                  \
    XX(shaft_out_torque_Nm, "N m")                                                                 \
    XX(housing_angle_rad, "rad")                                                                   \
    XX(housing_torque_Nm, "N m")                                                                   \
    XX(damping_Nspm, "N s/m")                                                                      \
    XX(damping_cmd_Nspm, "N s/m")                                                                  \
    XX(stator_current_A, "A")

enum {
#define XX(name, unit) FRAME_CH_##name,
    FRAME_CHANNELS(XX)
#undef XX
        FRAME_N_CHANNELS
};

typedef struct {
    double t;                   /* Unix seconds */
    double plant_t;             /* s since the current start-up */
    double v[FRAME_N_CHANNELS]; /* channel values in FRAME_CHANNELS order */
} frame_t;

/* Name and unit of each channel, in FRAME_CHANNELS order (common/frame.c). */
extern const char *const frame_channel_names[FRAME_N_CHANNELS];
extern const char *const frame_channel_units[FRAME_N_CHANNELS];

/* The index of the channel named name, or -1. */
int frame_channel_index(const char *name);

#endif
