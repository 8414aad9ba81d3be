// The script of the networks' Web Worker (WorkerPhotoTransfer starts it; its build is one self-contained
// file, so that a page of another origin can start it from a blob: URL).
import { TransferWorker } from './TransferWorker.js';

new TransferWorker(self).listen();
