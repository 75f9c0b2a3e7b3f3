/* Bearer tokens of the HTTP API: the token file (one "NAME TOKEN ROLE" a
 * line, ROLE rw, ro or ingest), lookup by a constant-time comparison against every token, and the
 * Authorization header's "Bearer <token>" form. No HTTP library here. */
#ifndef TORSION_AUTH_H
#define TORSION_AUTH_H

#include <stdbool.h>
#include <stddef.h>

#define AUTH_NAME_MAX   47  /* characters of a NAME (fits api_client_t.token_id) */
#define AUTH_TOKEN_MIN  16  /* characters of a TOKEN, at least ... */
#define AUTH_TOKEN_MAX  256 /* ... and at most */
#define AUTH_MAX_TOKENS 1024
#define AUTH_FILE_MAX   (1024 * 1024) /* bytes of a token file */

typedef enum {
    AUTH_NONE = 0, /* unknown token */
    AUTH_RO = 1,   /* reads only */
    AUTH_RW = 2,   /* reads and writes */
    AUTH_INGEST = 3, /* reads, and the one write of a rig's DAQ: POST /api/v1/ingest */
} auth_role_t;

typedef struct auth auth_t;

/* Parses a token file's text (len bytes, need not be NUL-terminated).
 * Lines: "NAME TOKEN rw|ro|ingest" separated by blanks; blank lines and lines whose
 * first non-blank character is '#' are skipped. NAME is 1..47 of
 * [A-Za-z0-9_.@-]; TOKEN is 16..256 of the RFC 6750 token characters
 * [A-Za-z0-9-._~+/=]; names and tokens are unique. Returns NULL with why on
 * the first bad line ("tokens: line 3: expected NAME TOKEN rw|ro|ingest") or when
 * out of memory. The text is copied. */
auth_t *auth_parse(const char *text, size_t len, char *why, size_t why_len);

/* Reads and parses a token file. It must be a regular file owned by this
 * process's user (or root) that neither group nor others may read, write or
 * execute (mode 0600 or 0400): like ssh with a private key, a looser mode is
 * refused, naming the fix ("tokens: /etc/torsiond/tokens: permissions 0644
 * are too open (...); run: chmod 600 /etc/torsiond/tokens"). NULL with why
 * when it cannot be read ("tokens: /etc/torsiond/tokens: No such file or
 * directory"), is refused, or is bad (auth_parse's messages with the path:
 * "tokens: /etc/torsiond/tokens: line 3: expected NAME TOKEN rw|ro|ingest"). */
auth_t *auth_load(const char *path, char *why, size_t why_len);

/* Wipes the tokens and frees; NULL accepted. */
void auth_destroy(auth_t *a);

/* Number of tokens (0 for NULL). */
int auth_count(const auth_t *a);

/* Role of a presented token (len bytes). Compares against every token in
 * time that depends neither on which token matches nor on how much of one
 * matches. On a match copies the token's NAME into name[name_len] (if name
 * is not NULL). a may be NULL (no tokens: AUTH_NONE). */
auth_role_t auth_lookup(const auth_t *a, const char *token, size_t len, char *name,
                        size_t name_len);

/* Splits an Authorization header value "Bearer <token>" (scheme
 * case-insensitive, blanks around the token allowed). Returns 0 with *token
 * pointing into header and *len its length, or TD_EINVAL (NULL header, other
 * scheme, empty or blank-containing token). */
int auth_bearer(const char *header, const char **token, size_t *len);

#endif
