/* The release of torsiond and torsion, printed by --version of both
 * programs and named in their manuals' footers (man/). */
#ifndef TORSION_VERSION_H
#define TORSION_VERSION_H

#define TD_VERSION "0.9.0"

#endif
