/* The command out of rig mode: a sender thread, woken by the engine every
 * control period, sends the newest command as one UDP datagram in line
 * protocol to the actuator driver (command_udp = HOST:PORT) and hands it to
 * a hook (the MQTT publisher, wired by the daemon). The engine thread only
 * writes a seqlock slot and posts a semaphore (cmdout_post): it never waits
 * for the network. A sender that falls behind sends the newest command and
 * counts the ones it skipped. Format: docs/rig.md, "The command out". */
#ifndef TORSION_CMDOUT_H
#define TORSION_CMDOUT_H

#include <stdbool.h>
#include <stddef.h>

#include "common/buf.h"
#include "daemon/engine.h"

/* Called on the sender thread with each command sent and its line (len
 * bytes, no newline); must not block for long. */
typedef void (*cmdout_hook_fn)(void *ctx, const engine_command_t *c, const char *line,
                               size_t len);

typedef struct {
    const char *target; /* "HOST:PORT" or "[V6]:PORT" (copied); NULL or "": no datagrams */
    cmdout_hook_fn hook; /* NULL: none */
    void *hook_ctx;
} cmdout_config_t;

typedef struct cmdout cmdout_t;

/* Resolves the target (its first address), opens a UDP socket connected to
 * it and starts the sender thread. NULL with why: TD_EINVAL-like faults
 * ("command_udp: cannot resolve no.such.host: Name or service not known",
 * "command_udp: expected HOST:PORT (PORT 1..65535)") or no thread or memory;
 * *rc (if not NULL) says which (TD_EINVAL, TD_EUNAVAIL: the resolver cannot
 * answer now, TD_ENOMEM, TD_EIO). */
cmdout_t *cmdout_start(const cmdout_config_t *cfg, int *rc, char *why, size_t why_len);

/* Stops the thread, closes the socket, frees. NULL accepted. */
void cmdout_stop(cmdout_t *c);

/* Engine thread (the one writer): the command of this period. Copies it
 * into the slot and wakes the sender; never blocks, allocates or logs. */
void cmdout_post(cmdout_t *c, const engine_command_t *cmd);

/* cmdout_post in the shape of engine_config_t.on_command (ctx: the cmdout_t). */
void cmdout_on_command(void *ctx, const engine_command_t *cmd);

/* The line of a command (RIG_DESIGN.md, one datagram):
 *   torsion_command damping_Nspm=<c>,fallback=<0i|1i>,sample_t=<Unix s>,ctl_t=<s>,seq=<n>i <t_ns>
 * numbers with 17 significant digits (they read back as the same double);
 * sample_t left out while there is no sample (NaN); t_ns the command's time
 * in ns (as exact as the double t: 0.24 us at today's epoch). Appends to b
 * (no newline). */
void cmdout_format(const engine_command_t *cmd, buf_t *b);

typedef struct {
    unsigned long sent;    /* datagrams sent */
    unsigned long errors;  /* sends that failed (no receiver: ECONNREFUSED, ...) */
    unsigned long skipped; /* commands the sender never saw: it was behind */
    unsigned long hooked;  /* commands handed to the hook */
    char target[96];       /* the address sent to ("" if none) */
    char last_error[128];  /* the last send error, "" if none */
} cmdout_stats_t;

/* A consistent copy. Any thread. */
void cmdout_stats(cmdout_t *c, cmdout_stats_t *st);

#endif
