// Errors of the player. A FormatError is a file the player cannot read (the Python reader raises
// skingim.errors.FormatError for the same cases); its message is shown in the page.

export class FormatError extends Error {
  constructor(message) {
    super(message);
    this.name = 'FormatError';
  }
}

export class UnsupportedError extends Error {
  constructor(message) {
    super(message);
    this.name = 'UnsupportedError';
  }
}
