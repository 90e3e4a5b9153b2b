/* The road under the decks (road_deck.c), as vehicle.c's surface under a tire reads it: track t (0 left,
 * 1 right) of a VehicleRoad (vehicle.h) under a tire at zk, in patch coordinates xi. */
#ifndef ROAD_DECK_H
#define ROAD_DECK_H

#include "vehicle.h"

/* whether track t is level over the deck part [lo, hi] (*w: that level) and an upper bound there (*top) */
int road_level(const VehicleRoad *road, int t, double zk, double lo, double hi, double *w, double *top);
/* the pieces (lo, hi, wa, g) of track t over [lo, hi] of a deck at offset dh reaching into |xi| < rho,
 * appended at ramps + 4 *nr */
void road_pieces(const VehicleRoad *road, int t, double zk, double lo, double hi, double dh, double rho,
                 double *ramps, int *nr);
/* track t at patch coordinate xi (0 outside the grid) */
double road_at(const VehicleRoad *road, int t, double zk, double xi);

#endif
