/* A consistent copy of a store's database while its writer runs (SQLite's
 * online backup API in one step: one read transaction, which in WAL mode
 * never blocks the writer), checked and published without replacing
 * anything. Any thread or process; the writer is not told. */
#ifndef TORSION_BACKUP_H
#define TORSION_BACKUP_H

#include <stddef.h>

typedef struct {
    long long pages; /* pages copied */
    long long bytes; /* size of the copy */
    double seconds;  /* copy, check and publish, wall-clock s */
} store_backup_stats_t;

/* Copies the database src (a torsiond store: it must have the store's meta
 * table) to the new file dst: the state of the last transaction committed
 * when the copy began, as one self-contained file (rollback journal mode,
 * no -wal beside it). The copy must pass PRAGMA integrity_check before it
 * appears under dst, and it appears whole or not at all (written as
 * dst.tmp-PID, synced, then linked to dst, which never replaces a file).
 * The copy keeps the source's clean-shutdown marker: a store opened on it
 * repairs what a crash could leave, as after any unclean stop.
 * Returns 0 with *st (may be NULL) filled, or with why:
 * TD_ECONFLICT dst exists; TD_EINVAL src missing or not a store;
 * TD_ECORRUPT the source or the copy fails its check; TD_EBUSY the source
 * stayed locked; TD_EFULL, TD_EIO writing the copy. No file is left at dst
 * or beside it on failure. */
int store_backup(const char *src, const char *dst, store_backup_stats_t *st, char *why,
                 size_t why_len);

#endif
