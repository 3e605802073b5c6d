/**
 * What the caller may do on a project, from its role there (`you` in GET /api/projects/{id} and
 * in the projects list; server/access.py's levels): a viewer opens and measures, an editor also
 * changes (metadata, uploads, jobs, annotations, tours, scale, publishing, deleting measurements),
 * an owner also deletes the project and gives roles. The app hides what the role cannot use; the
 * server's access check of each route stays the real guard (and its refusal is still shown).
 */

export type ProjectRole = 'owner' | 'editor' | 'viewer';

export interface Can {
  /** the caller's role (null: the server did not say, as an older one would not) */
  role: ProjectRole | null;
  /** change the project (the `edit` level) */
  edit: boolean;
  /** delete it and give roles (the `own` level) */
  own: boolean;
}

export function canOf(you: ProjectRole | null | undefined): Can {
  // no `you` at all: a server from before roles reached the app; show everything, as before
  if (you === undefined || you === null) return { role: null, edit: true, own: true };
  return { role: you, edit: you !== 'viewer', own: you === 'owner' };
}

/** The sentence that tells a viewer or an editor why some controls are not there. */
export function roleNote(can: Can): string | null {
  if (can.role === 'viewer') return 'You can view and measure this project (viewer).';
  if (can.role === 'editor') return 'You can change this project (editor); only its owners delete it and give roles.';
  return null;
}
