/* The UDP listener of rig mode: line-protocol datagrams (one datagram, one
 * or more lines, all or nothing), for DAQs that fire and forget at 1 kHz.
 * Each datagram is parsed and handed to the hub without waiting for storage
 * (daemon/rig.h, rig_ingest with wait = false): a datagram the parser
 * refuses is counted bad and logged (rate-limited), one storage cannot take
 * is counted dropped; UDP has no answer to give. Off unless udp_listen is
 * set (docs/rig.md, "UDP"). */
#ifndef TORSION_UDP_H
#define TORSION_UDP_H

#include <stddef.h>

#include "daemon/rig.h"

#define UDP_DATAGRAM_MAX 65535 /* bytes read of a datagram; a longer one is bad */
#define UDP_RCVBUF       (4 << 20) /* SO_RCVBUF asked for: bursts wait in the kernel */

/* Binds a UDP socket to "ADDR:PORT" (or "[V6]:PORT"; port 0: any free one).
 * 0 with *fd and the bound address in bound ("127.0.0.1:41234"); else, with
 * why ("udp_listen: cannot listen on 127.0.0.1:9000: Address already in
 * use"), TD_EBUSY (port in use), TD_EUNAVAIL (the resolver cannot answer
 * now), TD_EINVAL (bad text, unknown host, an address not of this host). */
int udp_open(const char *addr_port, int *fd, char *bound, size_t bound_len, char *why,
             size_t why_len);

typedef struct udp udp_t;

/* Starts the listener thread on fd (from udp_open; owned from here, also on
 * failure) feeding rig (borrowed: it must outlive udp_stop). NULL with why
 * when no thread or memory. */
udp_t *udp_start(int fd, rig_t *rig, char *why, size_t why_len);

/* Stops the thread (within 0.1 s), closes the socket, frees. NULL accepted. */
void udp_stop(udp_t *u);

typedef struct {
    unsigned long datagrams; /* received */
    unsigned long accepted;  /* taken by the hub and storage */
    unsigned long bad;       /* refused by the parser (or longer than UDP_DATAGRAM_MAX) */
    unsigned long dropped;   /* well formed, but storage could not take them */
    unsigned long samples;   /* in the accepted ones */
    char last_error[200];    /* why the last bad or dropped one was refused, "" if none */
} udp_stats_t;

/* A consistent copy. Any thread. */
void udp_stats(udp_t *u, udp_stats_t *st);

#endif
