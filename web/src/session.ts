// The signed-in token, kept in sessionStorage: it lives as long as the tab and is never
// written anywhere the next visitor of the machine would find it after closing the tab.

const KEY = 'roadtruth.token';
const listeners: ((message?: string) => void)[] = [];

/** The token, or null when signed out. */
export function token(): string | null {
  return sessionStorage.getItem(KEY);
}

export function signIn(value: string): void {
  sessionStorage.setItem(KEY, value.trim());
}

/** Forget the token and tell the page (which shows the sign-in form, with `message`). */
export function signOut(message?: string): void {
  sessionStorage.removeItem(KEY);
  for (const l of listeners) l(message);
}

export function onSignOut(listener: (message?: string) => void): void {
  listeners.push(listener);
}
