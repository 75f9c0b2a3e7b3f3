/* torsiond configuration: a file of "key = value" lines ('#' comments),
 * overridden by command-line flags. Every key is documented in
 * docs/operations.md and systemd/torsiond.conf. */
#ifndef TORSION_CONFIG_H
#define TORSION_CONFIG_H

#include <stdbool.h>
#include <stddef.h>

#define CFG_STR         256
#define SPIN_US_DEFAULT 100.0

typedef struct {
    char bind[64];            /* 127.0.0.1 */
    int port;                 /* 8080; 0 = any free port */
    char db[CFG_STR];         /* ./var/torsiond.db */
    char token_file[CFG_STR]; /* "" = writes refused */
    char plant[CFG_STR];      /* "" = the built-in reference drive */
    char static_dir[CFG_STR]; /* dashboard files; "" = none */
    double speed;             /* speed factor (1 = real time) */
    char model[16];           /* hybrid | fem */
    char damping[16];         /* initial damping mode: off | constant | semi-active */
    double damping_Nspm;      /* initial constant damping */
    double epsilon;           /* initial semi-active epsilon */
    bool protect_reads;
    double retention_raw_s, retention_1s_s, retention_1m_s;
    int log_level;  /* syslog priority number, 6 = info */
    double spin_us; /* engine wakes this early and spins to the deadline */
    int engine_cpu; /* pin the engine thread to this CPU; -1 = no pinning */
} config_t;

void config_default(config_t *c);

/* Reads a config file into *c (keys not given keep their values). Returns 0,
 * or 2 with "FILE:LINE: reason" in why. */
int config_load(config_t *c, const char *path, char *why, size_t why_len);

/* Applies command-line flags (argv[1..argc)). Sets *config_path when
 * --config is given (to be loaded first by the caller), *check for
 * --check-config, *help for --help. Returns 0 or 2 with why. */
int config_args(config_t *c, int argc, char **argv, const char **config_path, bool *check,
                bool *help, char *why, size_t why_len);

/* Checks ranges and combinations; 0 or 2 with why naming the key. */
int config_check(const config_t *c, char *why, size_t why_len);

/* The flags, for --help. */
extern const char config_usage[];

#endif
