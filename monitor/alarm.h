/* Alarms as ISA-18.2 / IEC 62682 manage them, at the scale of one drive: a
 * definition (quantity, threshold, direction, severity, deadband, on-delay,
 * off-delay, latching), a state machine evaluated against a value and a
 * time, acknowledgement and shelving, and every transition reported to a
 * callback (the daemon makes them events). Pure: no threads, no I/O, no
 * allocation; the caller owns each alarm_t and serialises calls on it.
 *
 * States (alarm_state):
 *   normal               not in alarm, nothing to acknowledge
 *   active_unacked       raised, not yet acknowledged
 *   active_acked         raised and acknowledged
 *   cleared_unacked      the condition is over but the raise was not
 *                        acknowledged (latched alarms only): shown until
 *                        an acknowledgement returns it to normal
 *   shelved              suppressed by an operator until a stated time
 *
 * Raise: the value has been beyond the threshold (above it for high, below
 * it for low) at every evaluation for at least on_delay_s. Clear: while
 * raised, the value has been back by the deadband (at or below threshold -
 * deadband for high) at every evaluation for at least off_delay_s. Times
 * are those given to alarm_eval (s, any clock, non-decreasing per alarm):
 * an alarm evaluated once per 1 s window raises at the first evaluation
 * on_delay_s or more after the first one beyond the threshold. */
#ifndef TORSION_ALARM_H
#define TORSION_ALARM_H

#include <stdbool.h>
#include <stddef.h>

#define ALARM_ID_MAX  32 /* bytes of an id with its NUL: [a-z0-9_], 1..31 characters */
#define ALARM_WHO_MAX 48 /* bytes of a token name with its NUL */
#define ALARM_SHELVE_MAX_S (24 * 3600.0) /* the longest shelving */

/* The quantities an alarm may watch: name, unit (as a definition's unit=
 * names it), what it is. Torques are per M_n (the reference drive's M_n is
 * 143 N m at the motor shaft); the booleans are 1 or 0. */
#define ALARM_QUANTITIES(XX)                                                                       \
    XX(shaft_in_pp, "Mn", "peak-to-peak input-shaft torque over the window")                       \
    XX(shaft_out_pp, "Mn", "peak-to-peak output-shaft torque over the window")                     \
    XX(shaft_in_rms, "Mn", "RMS input-shaft torque over the window")                               \
    XX(shaft_out_rms, "Mn", "RMS output-shaft torque over the window")                             \
    XX(housing_angle, "rad", "largest |housing angle| over the window")                            \
    XX(speed_dev, "pct", "mean motor speed over the window minus nominal, per cent of nominal")    \
    XX(controller_fallback, "bool", "1 while the controller runs on its safe fallback")            \
    XX(measurements_stale, "bool", "1 while the rig's housing samples are older than allowed")     \
    XX(storage_error, "bool", "1 while storage fails (disk full, write errors)")                   \
    XX(engine_overruns, "count", "engine period overruns in the engine's timing window")          \
    XX(fatigue_rate, "per_h", "largest shaft section's fatigue damage rate, Miner damage per hour") \
    XX(mode_drift_pct, "pct", "largest |tracked - model| / model of the coupled modes, per cent") \
    XX(mode_shift_pct, "pct", "largest |tracked - baseline| / baseline of coupled modes, per cent") 

typedef enum {
#define XX(name, unit, what) ALARM_Q_##name,
    ALARM_QUANTITIES(XX)
#undef XX
        ALARM_N_QUANTITIES
} alarm_qty_t;

extern const char *const alarm_qty_names[ALARM_N_QUANTITIES];
extern const char *const alarm_qty_units[ALARM_N_QUANTITIES];
extern const char *const alarm_qty_descriptions[ALARM_N_QUANTITIES];

typedef enum { ALARM_HIGH, ALARM_LOW } alarm_dir_t;
typedef enum { ALARM_WARNING, ALARM_CRITICAL } alarm_sev_t;

typedef enum {
    ALARM_NORMAL,
    ALARM_ACTIVE_UNACKED,
    ALARM_ACTIVE_ACKED,
    ALARM_CLEARED_UNACKED,
    ALARM_SHELVED,
} alarm_state_t;

typedef enum {
    ALARM_TR_RAISE,   /* to active_unacked */
    ALARM_TR_CLEAR,   /* the condition ended: to normal or cleared_unacked */
    ALARM_TR_ACK,     /* acknowledged: active_acked, or normal from cleared_unacked */
    ALARM_TR_SHELVE,  /* to shelved */
    ALARM_TR_UNSHELVE /* the shelving expired: evaluated again from normal */
} alarm_tr_t;

typedef struct {
    char id[ALARM_ID_MAX];
    alarm_qty_t qty;
    double threshold;   /* in the quantity's unit (alarm_qty_units) */
    alarm_dir_t dir;    /* high: alarm above the threshold; low: below it */
    alarm_sev_t sev;
    double deadband;    /* >= 0, same unit: how far back the value must come to clear */
    double on_delay_s;  /* >= 0 */
    double off_delay_s; /* >= 0 */
    bool latched;       /* a raise stays shown (cleared_unacked) until acknowledged */
} alarm_def_t;

typedef struct {
    alarm_def_t def;
    bool active;         /* raised and not cleared */
    bool unacked;        /* the last raise is not acknowledged */
    double shelved_until; /* shelved until an evaluation at or after it (0: not shelved) */
    double cond_since;   /* NaN, or when the value went beyond the threshold */
    double clear_since;  /* NaN, or (while active) when it came back by the deadband */
    double since;        /* time of the last state change (0: none yet) */
    double raised_t;     /* the last raise (0: none) */
    double trip_value;   /* the value that raised it (NaN: none yet) */
    double value, value_t; /* the last value evaluated and when (NaN, 0: none) */
    double cleared_t, acked_t; /* the last clear and acknowledgement (0: none) */
    char acked_by[ALARM_WHO_MAX];   /* the token that acknowledged ("" none) */
    char shelved_by[ALARM_WHO_MAX]; /* the token that shelved it ("" none) */
    unsigned long raises;           /* since start */
} alarm_t;

/* A transition of a (its state already updated) at time t. Called from
 * within alarm_eval, alarm_ack and alarm_shelve, on their caller's thread;
 * it must not call back into a. */
typedef void (*alarm_cb_t)(void *ctx, const alarm_t *a, alarm_tr_t tr, double t);

/* Names: "normal", "active_unacked", "active_acked", "cleared_unacked",
 * "shelved"; "raise", "clear", "ack", "shelve", "unshelve"; "warning",
 * "critical"; "high", "low". */
const char *alarm_state_name(alarm_state_t s);
const char *alarm_tr_name(alarm_tr_t tr);
const char *alarm_sev_name(alarm_sev_t s);
const char *alarm_dir_name(alarm_dir_t d);

/* The quantity named name: 0 with *q, or TD_EINVAL. */
int alarm_qty_parse(const char *name, alarm_qty_t *q);

/* Parses a definition's text, space-separated key=value words:
 *   quantity=shaft_in_pp threshold=8.5 [unit=Mn] [severity=warning|critical]
 *   [direction=high|low] [deadband=0.5] [on_delay_s=2] [off_delay_s=5]
 *   [latched=true|false]
 * quantity and threshold are required; unit, if given, must be the
 * quantity's; the rest default to warning, high, 0, 0, 0, true. Each key
 * at most once; numbers are decimal and finite; deadband and delays >= 0
 * (delays at most 3600 s). id must be 1..31 of [a-z0-9_]. Returns 0 with
 * *out, or TD_EINVAL with why naming the word ("threshold: expected a
 * number, got 'x'", "unit: shaft_in_pp is in Mn, got 'Nm'"). Pure. */
int alarm_def_parse(const char *id, const char *spec, alarm_def_t *out, char *why,
                    size_t why_len);

/* A normal alarm of definition d (copied). */
void alarm_init(alarm_t *a, const alarm_def_t *d);

/* The state now. */
alarm_state_t alarm_state(const alarm_t *a);

/* Evaluates value at time t (s; not before the last evaluation's): raises
 * or clears as the header says, ends an expired shelving first (unshelve),
 * and reports each transition to cb (may be NULL). A NaN value (no data)
 * changes nothing. */
void alarm_eval(alarm_t *a, double value, double t, alarm_cb_t cb, void *ctx);

/* Acknowledges at time t by who (copied, cut to ALARM_WHO_MAX - 1; NULL:
 * ""): active_unacked becomes active_acked, cleared_unacked becomes normal,
 * and cb hears ALARM_TR_ACK. Returns 0, or TD_ECONFLICT (nothing to
 * acknowledge: normal, active_acked or shelved) with nothing changed. */
int alarm_ack(alarm_t *a, double t, const char *who, alarm_cb_t cb, void *ctx);

/* Whether alarm_ack would do something now. */
bool alarm_ackable(const alarm_t *a);

/* Shelves at time t for duration_s (in (0, ALARM_SHELVE_MAX_S]) by who: the
 * alarm shows shelved, is neither raised nor in need of acknowledgement,
 * and at the first evaluation at or after t + duration_s it unshelves and
 * is evaluated as usual (a condition that held through the shelving raises
 * then, its on-delay counted from when it began). Shelving a shelved alarm
 * sets the new end. 0, or TD_EINVAL (duration out of range). */
int alarm_shelve(alarm_t *a, double t, double duration_s, const char *who, alarm_cb_t cb,
                 void *ctx);

#endif
