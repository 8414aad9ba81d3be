/**
 * Waits for things that load side by side (networks, say), each with a `close()`: all of them, or none. When
 * one fails, those that loaded are closed, so nothing is left holding memory, and the first failure (in the
 * order given) is thrown.
 *
 * @template T
 * @param {Array<Promise<T>|T>} loading - Each thing as it loads; null or undefined for one not wanted.
 * @returns {Promise<T[]>} Each thing, in the order given.
 * @throws {*} The first failure, once the others have loaded and been closed.
 */
export async function allOrClose(loading) {
  const settled = await Promise.allSettled(loading);
  const failed = settled.find(({ status }) => status === 'rejected');
  if (!failed) return settled.map(({ value }) => value);
  const loaded = settled.filter(({ status, value }) => status === 'fulfilled' && value);
  await Promise.allSettled(loaded.map(({ value }) => value.close()));
  throw failed.reason;
}
