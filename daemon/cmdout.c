/* The command out (daemon/cmdout.h): a seqlock slot the engine writes, a
 * semaphore it posts at most once per wake of the sender, and the sender
 * thread with its connected UDP socket. */
#include "daemon/cmdout.h"

#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <netdb.h>
#include <pthread.h>
#include <semaphore.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "common/err.h"
#include "common/log.h"
#include "common/thread.h"
#include "daemon/config.h"

#define WORDS     7 /* the command as 64-bit words in the slot */
#define SEQ_TRIES 8

struct cmdout {
    /* the slot: one writer (the engine), one reader (the sender) */
    _Atomic unsigned seq;
    _Atomic uint64_t w[WORDS];
    _Atomic bool pending; /* posted and not yet taken: the semaphore stays at most 1 */
    _Atomic bool stop;
    sem_t wake;
    pthread_t thread;
    bool started;
    int fd; /* -1: no target */
    cmdout_hook_fn hook;
    void *hook_ctx;
    pthread_mutex_t mu; /* guards st */
    cmdout_stats_t st;
};

static uint64_t bits(double d)
{
    uint64_t u;
    memcpy(&u, &d, sizeof u);
    return u;
}

static double dbl(uint64_t u)
{
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

void cmdout_post(cmdout_t *c, const engine_command_t *cmd)
{
    const uint64_t w[WORDS] = {cmd->seq,        bits(cmd->t),        bits(cmd->damping_Nspm),
                               (uint64_t)cmd->mode, (uint64_t)cmd->fallback, bits(cmd->sample_t),
                               bits(cmd->ctl_t)};
    unsigned q = atomic_load_explicit(&c->seq, memory_order_relaxed);
    atomic_store_explicit(&c->seq, q + 1, memory_order_relaxed);
    for (int i = 0; i < WORDS; i++) /* release: see daemon/source_rig.c */
        atomic_store_explicit(&c->w[i], w[i], memory_order_release);
    atomic_store_explicit(&c->seq, q + 2, memory_order_release);
    if (!atomic_exchange_explicit(&c->pending, true, memory_order_acq_rel))
        sem_post(&c->wake); /* never blocks */
}

void cmdout_on_command(void *ctx, const engine_command_t *cmd)
{
    cmdout_post(ctx, cmd);
}

static bool slot_read(cmdout_t *c, engine_command_t *out)
{
    for (int k = 0; k < SEQ_TRIES; k++) {
        unsigned q = atomic_load_explicit(&c->seq, memory_order_acquire);
        if (q & 1u)
            continue;
        uint64_t w[WORDS];
        for (int i = 0; i < WORDS; i++)
            w[i] = atomic_load_explicit(&c->w[i], memory_order_acquire);
        if (atomic_load_explicit(&c->seq, memory_order_relaxed) != q)
            continue;
        *out = (engine_command_t){.seq = w[0],
                                  .t = dbl(w[1]),
                                  .damping_Nspm = dbl(w[2]),
                                  .mode = (ctl_mode_t)w[3],
                                  .fallback = w[4] != 0,
                                  .sample_t = dbl(w[5]),
                                  .ctl_t = dbl(w[6])};
        return true;
    }
    return false;
}

void cmdout_format(const engine_command_t *cmd, buf_t *b)
{
    buf_printf(b, "torsion_command damping_Nspm=%.17g,fallback=%di", cmd->damping_Nspm,
               cmd->fallback ? 1 : 0);
    if (isfinite(cmd->sample_t))
        buf_printf(b, ",sample_t=%.17g", cmd->sample_t);
    if (isfinite(cmd->ctl_t))
        buf_printf(b, ",ctl_t=%.17g", cmd->ctl_t);
    /* whole seconds and the fraction apart: t * 1e9 would round to 256 ns at today's epoch */
    double sec = floor(cmd->t);
    long long ns = (long long)sec * 1000000000LL + llround((cmd->t - sec) * 1e9);
    buf_printf(b, ",seq=%llui %lld", (unsigned long long)cmd->seq, ns);
}

static void *sender_main(void *arg)
{
    cmdout_t *c = arg;
    thread_name("td-cmdout");
    uint64_t last = 0;
    buf_t line = BUF_INIT;
    for (;;) {
        while (sem_wait(&c->wake) != 0 && errno == EINTR)
            ;
        if (atomic_load(&c->stop))
            break;
        atomic_store_explicit(&c->pending, false, memory_order_release);
        engine_command_t cmd;
        if (!slot_read(c, &cmd) || cmd.seq == last)
            continue; /* being written again: the next post wakes us */
        unsigned long skipped = cmd.seq > last + 1 ? (unsigned long)(cmd.seq - last - 1) : 0;
        last = cmd.seq;
        buf_reset(&line);
        cmdout_format(&cmd, &line);
        if (buf_error(&line))
            continue;
        int err = 0;
        if (c->fd >= 0 && send(c->fd, buf_str(&line), line.len, MSG_DONTWAIT | MSG_NOSIGNAL) < 0)
            err = errno;
        pthread_mutex_lock(&c->mu);
        c->st.skipped += skipped;
        c->st.hooked += c->hook != NULL;
        if (c->fd >= 0 && !err)
            c->st.sent++;
        if (err) {
            c->st.errors++;
            snprintf(c->st.last_error, sizeof c->st.last_error, "%s", strerror(err));
        }
        pthread_mutex_unlock(&c->mu);
        if (err)
            LOG_RATELIMITED(LOG_WARNING, "cmdout", "command to %s not sent: %s", c->st.target,
                            strerror(err));
        if (c->hook) /* after the counts: what the hook sees is counted */
            c->hook(c->hook_ctx, &cmd, buf_str(&line), line.len);
    }
    buf_reset(&line);
    return NULL;
}

/* A UDP socket connected to target; 0 or a code with why. */
static int open_target(const char *target, int *fd, char *shown, size_t shown_len, char *why,
                       size_t why_len)
{
    char host[256];
    int port;
    if (config_host_port(target, host, sizeof host, &port) < 0 || port < 1) {
        td_why(why, why_len, "command_udp: expected HOST:PORT (PORT 1..65535), got '%s'", target);
        return TD_EINVAL;
    }
    char ps[16];
    snprintf(ps, sizeof ps, "%d", port);
    struct addrinfo hints = {.ai_socktype = SOCK_DGRAM, .ai_flags = AI_NUMERICSERV}, *ai = NULL;
    int g = getaddrinfo(host, ps, &hints, &ai);
    if (g) {
        td_why(why, why_len, "command_udp: cannot resolve %s: %s", host, gai_strerror(g));
        return g == EAI_AGAIN ? TD_EUNAVAIL : TD_EINVAL;
    }
    int s = socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC, 0);
    int e = s < 0 ? errno : connect(s, ai->ai_addr, ai->ai_addrlen) ? errno : 0;
    char addr[INET6_ADDRSTRLEN] = "?";
    const void *in = ai->ai_family == AF_INET6
                         ? (const void *)&((struct sockaddr_in6 *)ai->ai_addr)->sin6_addr
                         : (const void *)&((struct sockaddr_in *)ai->ai_addr)->sin_addr;
    inet_ntop(ai->ai_family, in, addr, sizeof addr);
    snprintf(shown, shown_len, ai->ai_family == AF_INET6 ? "[%s]:%d" : "%s:%d", addr, port);
    freeaddrinfo(ai);
    if (e) {
        if (s >= 0)
            close(s);
        td_why(why, why_len, "command_udp: %s: %s", shown, strerror(e));
        return TD_EINVAL;
    }
    *fd = s;
    return 0;
}

cmdout_t *cmdout_start(const cmdout_config_t *cfg, int *rc, char *why, size_t why_len)
{
    int dummy;
    rc = rc ? rc : &dummy;
    *rc = TD_ENOMEM;
    cmdout_t *c = calloc(1, sizeof *c);
    if (!c) {
        td_why(why, why_len, "command_udp: out of memory");
        return NULL;
    }
    c->fd = -1;
    c->hook = cfg->hook;
    c->hook_ctx = cfg->hook_ctx;
    atomic_init(&c->seq, 0);
    for (int i = 0; i < WORDS; i++)
        atomic_init(&c->w[i], 0);
    atomic_init(&c->pending, false);
    atomic_init(&c->stop, false);
    pthread_mutex_init(&c->mu, NULL);
    if (sem_init(&c->wake, 0, 0) != 0) {
        pthread_mutex_destroy(&c->mu);
        free(c);
        td_why(why, why_len, "command_udp: %s", strerror(errno));
        *rc = TD_EIO;
        return NULL;
    }
    if (cfg->target && cfg->target[0] &&
        (*rc = open_target(cfg->target, &c->fd, c->st.target, sizeof c->st.target, why,
                           why_len)) < 0)
        goto out_stop;
    if (pthread_create(&c->thread, NULL, sender_main, c) != 0) {
        td_why(why, why_len, "command_udp: cannot start the sender thread");
        *rc = TD_ENOMEM;
        goto out_stop;
    }
    c->started = true;
    *rc = 0;
    return c;
out_stop:
    cmdout_stop(c);
    return NULL;
}

void cmdout_stop(cmdout_t *c)
{
    if (!c)
        return;
    if (c->started) {
        atomic_store(&c->stop, true);
        sem_post(&c->wake);
        pthread_join(c->thread, NULL);
    }
    if (c->fd >= 0)
        close(c->fd);
    sem_destroy(&c->wake);
    pthread_mutex_destroy(&c->mu);
    free(c);
}

void cmdout_stats(cmdout_t *c, cmdout_stats_t *st)
{
    pthread_mutex_lock(&c->mu);
    *st = c->st;
    pthread_mutex_unlock(&c->mu);
}
